// The skeleton drawing both pages share, the standalone viewer (html_viewer.h) and the
// live studio (src/serve/studio_page.h): a JavaScript class SkeletonView(canvas,
// parents) drawn on a plain 2D canvas (no library, works offline). view.draw(frames, f)
// draws frame f of `frames` (each a list of joints, [x, y, z] in millimetres, y up) on a
// floor grid around the root, with the root's trail on the floor up to frame f; the
// camera orbits while the mouse drags and zooms with the wheel.
#pragma once
#include <string>

namespace ms::exporter {

const std::string& skeleton_view_script();

}  // namespace ms::exporter
