"""The online archive: `avatar serve` (web.server) serves an archive over HTTP, read-only:
a live index page (web/static: it polls the index through web.catalog and updates without
a reload), a 3D player for every clip and synthesized motion (three.js, vendored at a
pinned version in web/static/vendor/three with its licence), and the archive's files as
downloads, only those web.files allows. Uses the engine only; it meets the daemon in the
archive's index and files, as the TUI does.

    web.server.ArchiveServer(root, host, port)   a ThreadingHTTPServer; .url, .serve_forever()
    web.catalog.Catalog(root).current()          the page's JSON, ETag, the files it may serve
    web.files.resolve(root_real, url_path, allowed)  a request path -> a file, or Refused (400/404)
    web.assets.Assets()                          the pages' files, in memory
"""
