// The live archive page: polls /api/archive.json (ETag / If-None-Match: an unchanged archive
// costs a 304), keeps one table row per clip keyed by its path, and filters and sorts them.
// Every name read from a file goes into the page as textContent: never markup.

const POLL_MS = 500;
const state = { etag: null, data: null, rows: new Map(), sort: { key: "category", dir: 1 }, first: true };

const $ = (id) => document.getElementById(id);

function el(tag, props = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(props)) {
    if (k === "text") node.textContent = v;
    else if (k === "className") node.className = v;
    else node.setAttribute(k, v);
  }
  for (const c of children) if (c) node.append(c);
  return node;
}

function link(href, text, download) {
  const a = el("a", { href, text });
  if (download) a.setAttribute("download", "");
  return a;
}

function playerHref(src, title) {
  return "/player?" + new URLSearchParams({ src, title }).toString();
}

function fmt(value, digits) {
  if (value === null || value === undefined) return "";
  return digits === undefined ? String(value) : Number(value).toFixed(digits);
}

function statusCell(clip) {
  const td = el("td", { className: "status" });
  if (clip.status === "error") td.append(el("span", { className: "error", text: "error: " + (clip.error || "") }));
  else if (clip.status === "duplicate") td.textContent = "duplicate of " + (clip.duplicate_of || "?");
  else td.textContent = clip.status;
  return td;
}

function clipRow(clip) {
  const tr = el("tr", { className: clip.status });
  tr.dataset.path = clip.path;
  tr.dataset.status = clip.status;
  const thumb = el("td");
  if (clip.thumbnail) thumb.append(el("img", { className: "thumb", src: clip.thumbnail, alt: clip.name, loading: "lazy" }));
  else thumb.append(el("div", { className: "slot", text: "no thumbnail" }));
  const files = el("td", { className: "files" });
  if (clip.play) files.append(el("a", { className: "play", href: playerHref(clip.play, clip.path), text: "▶ play" }));
  files.append(link(clip.original, "original", true));
  if (clip.skeleton) files.append(link(clip.skeleton, "skeleton (ASF)", true));
  if (clip.converted) files.append(link(clip.converted, "converted BVH", true));
  tr.append(
    thumb,
    el("td", { className: "name", text: clip.path }),
    el("td", { text: clip.category }),
    el("td", { text: clip.convention || "" }),
    el("td", { className: "num", text: fmt(clip.joints) }),
    el("td", { className: "num", text: fmt(clip.frames) }),
    el("td", { className: "num", text: clip.duration === null ? "" : fmt(clip.duration, 2) + " s" }),
    statusCell(clip),
    files,
  );
  return tr;
}

function missing(v) {
  return v === null || v === undefined || v === "";
}

function compare(x, y) {
  if (typeof x === "number" && typeof y === "number") return x - y;
  return String(x).localeCompare(String(y), undefined, { numeric: true, sensitivity: "base" });
}

// By the column clicked (again: the other way), then by path; empty cells always last.
function sorted(clips) {
  const { key, dir } = state.sort;
  const k = key === "name" ? "path" : key;
  return [...clips].sort((a, b) => {
    const x = a[k], y = b[k];
    if (missing(x) || missing(y)) {
      if (missing(x) !== missing(y)) return missing(x) ? 1 : -1;
    } else {
      const c = compare(x, y);
      if (c) return dir * c;
    }
    return compare(a.path, b.path);
  });
}

function matches(clip) {
  const name = $("filter-name").value.trim().toLowerCase();
  const category = $("filter-category").value;
  const status = $("filter-status").value;
  return (
    (!name || clip.path.toLowerCase().includes(name)) &&
    (!category || clip.category === category) &&
    (!status || clip.status === status)
  );
}

function renderClips() {
  const data = state.data;
  if (!data) return;
  const tbody = $("clips").tBodies[0];
  const seen = new Set();
  const shown = sorted(data.clips.filter(matches));
  for (const clip of data.clips) {
    const key = JSON.stringify(clip);
    const old = state.rows.get(clip.path);
    if (!old || old.key !== key) {
      const tr = clipRow(clip);
      if (!state.first) tr.classList.add("fresh");
      if (old) old.tr.replaceWith(tr);
      state.rows.set(clip.path, { key, tr });
    }
    seen.add(clip.path);
  }
  for (const [path, { tr }] of state.rows) {
    if (!seen.has(path)) {
      tr.remove();
      state.rows.delete(path);
    }
  }
  const wanted = shown.map((c) => state.rows.get(c.path).tr);
  const wantedSet = new Set(wanted);
  for (const tr of [...tbody.children]) if (!wantedSet.has(tr)) tr.remove();
  wanted.forEach((tr, i) => {
    if (tbody.children[i] !== tr) tbody.insertBefore(tr, tbody.children[i] || null);
  });
  $("shown").textContent = shown.length === data.clips.length ? "" : `${shown.length} of ${data.clips.length} shown`;
}

function renderCategories() {
  const select = $("filter-category");
  const current = select.value;
  const categories = [...new Set(state.data.clips.map((c) => c.category))].sort();
  const have = [...select.options].slice(1).map((o) => o.value);
  if (have.join("\n") === categories.join("\n")) return;
  select.replaceChildren(el("option", { value: "", text: "all" }), ...categories.map((c) => el("option", { value: c, text: c })));
  select.value = categories.includes(current) ? current : "";
}

function renderSynth() {
  const tbody = $("synth").tBodies[0];
  const rows = state.data.synth.map((s) => {
    const tr = el("tr");
    tr.dataset.name = s.name;
    const files = el("td", { className: "files" });
    files.append(el("a", { className: "play", href: playerHref(s.url, s.name), text: "▶ play" }), link(s.url, "BVH", true));
    tr.append(
      el("td", { className: "name", text: s.name }),
      el("td", { className: "num", text: (s.size / 1024).toFixed(0) + " KiB" }),
      el("td", { text: new Date(s.mtime * 1000).toLocaleString() }),
      files,
    );
    return tr;
  });
  if (!rows.length) rows.push(el("tr", {}, el("td", { colspan: "4", className: "hint", text: "none yet" })));
  tbody.replaceChildren(...rows);
}

function renderSummary() {
  const d = state.data;
  $("title").textContent = d.title;
  document.title = "avatar archive: " + d.title;
  const parts = Object.entries(d.counts).filter(([, n]) => n).map(([s, n]) => `${n} ${s}`);
  $("summary").textContent = `${d.clips.length} clips` + (parts.length ? ", " + parts.join(", ") : "") + `; ${d.synth.length} synthesized motions.`;
  const page = $("static-page");
  page.replaceChildren();
  if (d.static_page) page.append("The daemon's static page: ", link(d.static_page, "index.html"));
  document.body.dataset.generation = String(d.generation);
}

function render() {
  renderSummary();
  renderCategories();
  renderClips();
  renderSynth();
  state.first = false;
}

function setLive(text, stale) {
  const live = $("live");
  live.textContent = text;
  live.classList.toggle("stale", !!stale);
}

async function poll() {
  try {
    const headers = state.etag ? { "If-None-Match": state.etag } : {};
    const response = await fetch("/api/archive.json", { headers, cache: "no-store" });
    if (response.status === 200) {
      state.data = await response.json();
      state.etag = response.headers.get("ETag");
      render();
    } else if (response.status !== 304) {
      throw new Error(`the server answered ${response.status}`);
    }
    const d = state.data;
    const when = new Date().toLocaleTimeString();
    if (!d.indexed) setLive(`No index yet: start the daemon (avatar daemon ARCHIVE). Checked ${when}.`, true);
    else if (!d.daemon) setLive(`Live, but no daemon is running: new files wait until one starts. Checked ${when}.`, true);
    else setLive(`Live: the daemon is running; checked ${when}.`);
  } catch (err) {
    setLive(`Cannot reach the server (${err.message}); trying again.`, true);
  }
  setTimeout(poll, POLL_MS);
}

function sortBy(key) {
  state.sort = { key, dir: state.sort.key === key ? -state.sort.dir : 1 };
  for (const th of document.querySelectorAll("#clips th.sortable")) {
    if (th.dataset.key === key) th.setAttribute("aria-sort", state.sort.dir > 0 ? "ascending" : "descending");
    else th.removeAttribute("aria-sort");
  }
  renderClips();
}

for (const th of document.querySelectorAll("#clips th.sortable")) th.addEventListener("click", () => sortBy(th.dataset.key));
for (const id of ["filter-name", "filter-category", "filter-status"]) $(id).addEventListener("input", renderClips);
$("filters").addEventListener("submit", (e) => e.preventDefault());
poll();
