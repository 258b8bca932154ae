#include "src/export/html_viewer.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>

#include "src/export/skeleton_view.h"
#include "src/util/files.h"

namespace ms::exporter {

namespace {

// The page: the shared skeleton drawing (@VIEW@, skeleton_view.h) and the playback
// controls. @DATA@ is replaced by the motion's JSON.
constexpr const char* kPage = R"HTML(<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>@TITLE@</title>
<style>
body{margin:0;font-family:sans-serif;background:#1d1f21;color:#ddd}
#bar{display:flex;gap:10px;align-items:center;padding:8px}
#time{flex:1} canvas{display:block;width:100vw;height:calc(100vh - 90px)}
#caption{padding:4px 10px;font-size:20px;min-height:26px}
button{font-size:16px;width:80px}
</style></head><body>
<div id="caption"></div>
<canvas id="view"></canvas>
<div id="bar"><button id="play">pause</button><input id="time" type="range" min="0" value="0"><span id="clock"></span></div>
<script>
@VIEW@
const motion = @DATA@;
const canvas = document.getElementById('view'), view = new SkeletonView(canvas, motion.parents);
const time = document.getElementById('time'), play = document.getElementById('play');
const T = motion.joints.length; time.max = T - 1;
let frame = 0, playing = true, last = performance.now(), carry = 0;
function caption(f) { for (const s of motion.segments) if (f >= s.first && f < s.end) return s.caption; return ''; }
function tick(now) {
  // The first frame's timestamp may precede the performance.now() taken at load: no
  // negative steps (a negative frame index drew nothing).
  if (playing) { carry += Math.max(0, now - last) / 1000 * motion.fps; const step = Math.floor(carry); carry -= step; frame = (frame + step) % T; }
  last = now;
  view.draw(motion.joints, frame);
  document.getElementById('caption').textContent = caption(frame);
  document.getElementById('clock').textContent = (frame / motion.fps).toFixed(2) + ' / ' + ((T - 1) / motion.fps).toFixed(2) + ' s';
  time.value = frame;
  requestAnimationFrame(tick);
}
play.onclick = () => { playing = !playing; play.textContent = playing ? 'pause' : 'play'; };
time.oninput = () => { frame = +time.value; };
requestAnimationFrame(tick);
</script></body></html>
)HTML";

void replace(std::string& text, const std::string& key, const std::string& value) {
  const size_t at = text.find(key);
  if (at != std::string::npos) text.replace(at, key.size(), value);
}

}  // namespace

void write_html_viewer(const std::filesystem::path& path, const motion::JointMatrix& joints, double fps,
                       const std::vector<Segment>& segments, const std::string& title) {
  nlohmann::json segment_list = nlohmann::json::array();
  for (const auto& s : segments) segment_list.push_back({{"caption", s.caption}, {"first", s.first_frame}, {"end", s.end_frame}});
  const auto& parents = motion::Skeleton::parents();
  // JSON inside <script>: "</" must not appear (a caption could contain "</script>").
  std::string head = nlohmann::json{{"fps", fps},
                                    {"parents", std::vector<int>(parents.begin(), parents.end())},
                                    {"segments", segment_list}}
                         .dump();
  for (size_t at = head.find("</"); at != std::string::npos; at = head.find("</", at + 3)) head.replace(at, 2, "<\\/");
  head.pop_back();  // its closing brace: the joints come last
  std::string safe_title = title;
  for (const auto& [from, to] : {std::pair{"&", "&amp;"}, std::pair{"<", "&lt;"}, std::pair{">", "&gt;"}}) {
    for (size_t at = safe_title.find(from); at != std::string::npos; at = safe_title.find(from, at + std::strlen(to)))
      safe_title.replace(at, 1, to);
  }
  std::string page = kPage;
  replace(page, "@TITLE@", safe_title);
  replace(page, "@VIEW@", skeleton_view_script());
  const std::string data_key = "@DATA@";
  const size_t data_at = page.find(data_key);
  // The frames go straight into the file, in millimetres: a long motion's frames never
  // become a JSON tree in memory (tens of bytes per number, kept by the allocator after).
  write_file_atomic(path, [&](std::ostream& out) {
    out << page.substr(0, data_at) << head << ",\"joints\":[";
    for (Eigen::Index t = 0; t < joints.rows(); ++t) {
      out << (t ? ",[" : "[");
      for (int j = 0; j < motion::kJoints; ++j)
        out << (j ? ",[" : "[") << std::lround(joints(t, 3 * j) * 1000.0) << ','
            << std::lround(joints(t, 3 * j + 1) * 1000.0) << ',' << std::lround(joints(t, 3 * j + 2) * 1000.0) << ']';
      out << ']';
    }
    out << "]}" << page.substr(data_at + data_key.size());
  });
}

}  // namespace ms::exporter
