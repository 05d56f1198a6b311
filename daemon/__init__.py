"""The archive daemon: watch ARCHIVE, ingest every BVH dropped in (convert, index, HTML).

Modules: stability (has the file settled?), watcher (watchdog handler: enqueue only),
worker (parse + convert in a limited child process), ingest (the one ingest function),
html (index.html), service (the loop). See docs/archive.md.
"""
