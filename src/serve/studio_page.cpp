#include "src/serve/studio_page.h"

#include "src/export/skeleton_view.h"

namespace ms::serve {
namespace {

constexpr const char* kPage = R"HTML(<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>motionstream studio</title>
<link rel="icon" href="data:,">
<style>
body{margin:0;font-family:sans-serif;background:#1d1f21;color:#ddd;display:flex;height:100vh}
#stage{flex:1;display:flex;flex-direction:column;min-width:0}
#caption{padding:6px 12px;font-size:20px;min-height:28px}
canvas{flex:1;display:block;width:100%;min-height:0}
#bar{display:flex;gap:8px;align-items:center;padding:8px}
#time{flex:1} button{font-size:15px}
#panel{width:340px;padding:10px;border-left:1px solid #333;display:flex;flex-direction:column;gap:8px;overflow:auto}
#send{display:flex;gap:6px} #text{flex:1;font-size:15px;padding:4px} #seconds{width:64px;font-size:15px}
#status{min-height:40px;color:#f0c070} #instructions{margin:0;padding-left:22px}
#instructions li{margin:4px 0} .meta{color:#999;font-size:13px} .failed{color:#f07070}
a{color:#88aaff}
</style></head><body>
<div id="stage">
  <div id="caption"></div>
  <canvas id="view"></canvas>
  <div id="bar"><button id="play">pause</button><input id="time" type="range" min="0" max="0" value="0">
    <button id="live">live</button><span id="clock">0.00 / 0.00 s</span></div>
</div>
<div id="panel">
  <form id="send"><input id="text" placeholder="type an instruction, Enter sends" autocomplete="off" autofocus>
    <input id="seconds" type="number" min="0.4" step="0.1" placeholder="auto s" title="duration in seconds (empty: estimated)">
    <label title="replace the rest of what plays, after the token on screen"><input id="interrupt" type="checkbox"> interrupt</label>
    <button id="go" type="submit">send</button></form>
  <div id="status">connecting…</div>
  <ol id="instructions"></ol>
  <div>Download the motion so far: <a data-file="motion.npy" download>NPY</a> · <a data-file="joints.npy" download>joints NPY</a> ·
    <a data-file="motion.bvh" download>BVH</a> · <a data-file="motion.html" download>viewer</a></div>
  <div id="session">session: opening…</div>
</div>
<script>
@VIEW@
// studio.frames holds the frames from studio.base on (a gap, or frames let go of to keep
// the page's memory to the server's history window); frame numbers elsewhere are the stream's.
const studio = window.studio = {fps: 20, frames: [], base: 0, keep: Infinity, segments: [], captions_shown: [],
                                latencies_s: {}, frames_received: 0, frames_drawn: 0, generating: null, session: null,
                                cuts: []};
const canvas = document.getElementById('view'), time = document.getElementById('time');
const play = document.getElementById('play'), statusLine = document.getElementById('status');
const list = document.getElementById('instructions');
// A page opened on a running stream starts at its live end (the frames before it arrive
// too, for scrubbing back).
let view = null, playhead = 0, playing = true, last = performance.now(), shownCaption = null, note = '', liveFrom = 0;
const items = new Map();  // id -> what this page knows of the instruction

function item(id) {
  if (!items.has(id)) {
    const li = document.createElement('li');
    list.appendChild(li);
    items.set(id, {id, li, text: '', state: 'queued', sentAt: null, firstFrame: null, engine: null, onScreen: null, error: ''});
  }
  return items.get(id);
}
function render(it) {
  let meta = it.state;
  if (it.onScreen !== null) meta = 'on screen ' + it.onScreen.toFixed(2) + ' s after Enter';
  if (it.engine !== null) meta += ' · first frame decoded in ' + it.engine.toFixed(2) + ' s';
  if (it.state === 'failed') meta = 'failed: ' + it.error;
  it.li.innerHTML = '';
  it.li.appendChild(document.createTextNode(it.text));
  const span = document.createElement('div');
  span.className = 'meta' + (it.state === 'failed' ? ' failed' : '');
  span.textContent = meta;
  it.li.appendChild(span);
}
function segmentAt(f) {  // f: a frame of the stream
  for (let i = studio.segments.length - 1; i >= 0; i--) if (f >= studio.segments[i].first) return studio.segments[i];
  return null;
}

// The page's own session, or the one named by ?session=ID (a second page joins it).
async function openSession() {
  const named = new URLSearchParams(location.search).get('session');
  if (named) return named;
  const response = await fetch('/api/sessions', {method: 'POST'});
  const answer = await response.json();
  if (response.status !== 201) throw new Error(answer.error);
  history.replaceState(null, '', '?session=' + answer.id);
  return answer.id;
}
let api = null;
function listen(source) {
  source.addEventListener('hello', (e) => {
    const hello = JSON.parse(e.data);
    studio.fps = hello.fps;
    studio.keep = Math.max(1, Math.round(hello.history_seconds * hello.fps));
    if (!view) { view = new SkeletonView(canvas, hello.parents); liveFrom = hello.frames; }
    note = 'ready: type an instruction';
  });
  source.addEventListener('gap', (e) => {
    // The frames before first_frame are no longer held: start from there.
    const d = JSON.parse(e.data);
    studio.frames = []; studio.base = d.first_frame; playhead = 0;
  });
  source.addEventListener('queued', (e) => {
    const d = JSON.parse(e.data), it = item(d.id);
    it.text = d.text; render(it);
  });
  source.addEventListener('started', (e) => {
    const d = JSON.parse(e.data), it = item(d.id);
    it.text = d.text; it.state = 'generating'; it.firstFrame = d.first_frame; render(it);
    studio.segments.push({id: d.id, text: d.text, first: d.first_frame});
    studio.generating = {id: d.id, text: d.text, since: performance.now()};
  });
  source.addEventListener('frames', (e) => {
    const d = JSON.parse(e.data);
    for (const flat of d.millimetres) {
      const joints = [];
      for (let k = 0; k < flat.length; k += 3) joints.push([flat[k], flat[k + 1], flat[k + 2]]);
      studio.frames.push(joints);
    }
    studio.frames_received += d.millimetres.length;
    const extra = studio.frames.length - studio.keep;
    if (extra > 0) { studio.frames.splice(0, extra); studio.base += extra; playhead = Math.max(0, playhead - extra); }
    if (liveFrom > 0 && studio.base + studio.frames.length >= liveFrom) { playhead = liveFrom - 1 - studio.base; liveFrom = 0; }
    const it = items.get(d.id);
    if (it && it.state === 'generating') { it.state = 'playing'; render(it); }
    if (studio.generating && studio.generating.id === d.id) studio.generating = null;
  });
  source.addEventListener('cut', (e) => {
    // An interrupt replaces the frames from from_frame on.
    const d = JSON.parse(e.data);
    studio.frames.length = Math.max(0, Math.min(studio.frames.length, d.from_frame - studio.base));
    studio.segments = studio.segments.filter((s) => s.first < d.from_frame);
    playhead = Math.min(playhead, Math.max(0, studio.frames.length - 1));
    studio.cuts.push(d.from_frame);
  });
  source.addEventListener('finished', (e) => {
    const d = JSON.parse(e.data), it = item(d.id);
    it.engine = d.to_first_frame_s; if (it.state !== 'playing') it.state = 'done'; render(it);
  });
  source.addEventListener('failed', (e) => {
    const d = JSON.parse(e.data), it = item(d.id);
    it.state = 'failed'; it.error = d.error; render(it);
    if (studio.generating && studio.generating.id === d.id) studio.generating = null;
  });
  source.onerror = () => { note = 'connection lost: reconnecting…'; };
}
openSession().then((id) => {
  studio.session = id;
  api = '/api/sessions/' + id + '/';
  for (const a of document.querySelectorAll('a[data-file]')) a.href = api + a.dataset.file;
  const link = location.origin + location.pathname + '?session=' + id;
  document.getElementById('session').innerHTML = '';
  document.getElementById('session').append('session ' + id + ' · another page joins it at ',
                                             Object.assign(document.createElement('a'), {href: link, textContent: link}));
  listen(new EventSource(api + 'events'));
}).catch((error) => { note = 'no session: ' + error.message; });

document.getElementById('send').addEventListener('submit', async (e) => {
  e.preventDefault();
  const input = document.getElementById('text'), secondsInput = document.getElementById('seconds');
  const text = input.value.trim();
  if (!text) return;
  const seconds = secondsInput.value === '' ? null : Number(secondsInput.value);
  const interrupt = document.getElementById('interrupt').checked;
  const sentAt = performance.now();
  input.value = '';
  try {
    if (!api) { note = 'no session yet'; return; }
    const response = await fetch(api + 'instructions', {method: 'POST', headers: {'Content-Type': 'application/json'},
                                                       body: JSON.stringify({text, seconds, interrupt})});
    const answer = await response.json();
    if (response.status !== 202) { note = answer.error; return; }
    const it = item(answer.id);
    it.text = it.text || text; it.sentAt = sentAt; render(it);
  } catch (error) {
    note = 'could not send: ' + error;
  }
});
play.onclick = () => { playing = !playing; play.textContent = playing ? 'pause' : 'play'; };
time.oninput = () => { playhead = Number(time.value); };
document.getElementById('live').onclick = () => { playhead = Math.max(0, studio.frames.length - 1); playing = true; play.textContent = 'pause'; };

function tick(now) {
  // The first timestamp may precede the performance.now() taken at load: never step back.
  const dt = Math.max(0, now - last) / 1000;
  last = now;
  const end = Math.max(0, studio.frames.length - 1);
  if (playing) playhead = Math.min(end, playhead + dt * studio.fps);
  const f = Math.floor(playhead);
  if (view && studio.frames.length) {
    view.draw(studio.frames, f);
    studio.frames_drawn++;
    const segment = segmentAt(f + studio.base);
    const caption = segment ? segment.text : '';
    if (segment && caption !== shownCaption) {
      shownCaption = caption;
      studio.captions_shown.push(caption);
    }
    document.getElementById('caption').textContent = caption;
    const it = segment ? items.get(segment.id) : null;
    if (it && it.sentAt !== null && it.onScreen === null) {
      it.onScreen = (now - it.sentAt) / 1000;
      studio.latencies_s[it.id] = it.onScreen;
      render(it);
    }
  } else if (view) {
    view.draw([], 0);
  }
  time.max = end; time.value = f;
  document.getElementById('clock').textContent =
      ((f + studio.base) / studio.fps).toFixed(2) + ' / ' + ((end + studio.base) / studio.fps).toFixed(2) + ' s';
  statusLine.textContent = studio.generating
      ? 'generating “' + studio.generating.text + '”… ' + ((now - studio.generating.since) / 1000).toFixed(1) + ' s'
      : note;
  requestAnimationFrame(tick);
}
requestAnimationFrame(tick);
</script></body></html>
)HTML";

}  // namespace

const std::string& studio_page() {
  static const std::string page = [] {
    std::string text = kPage;
    const std::string key = "@VIEW@";
    text.replace(text.find(key), key.size(), exporter::skeleton_view_script());
    return text;
  }();
  return page;
}

}  // namespace ms::serve
