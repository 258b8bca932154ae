// The live studio page `motionstream serve` answers at "/": instructions typed in, the
// stream drawn as its frames arrive (src/export/skeleton_view.h), captions, queue and
// latencies, scrubbing back through everything produced, downloads. Self-contained: no
// script or style from elsewhere, so it works offline. For tests it keeps what it shows
// in `window.studio` (frames received and drawn, captions in the order shown, latencies).
#pragma once
#include <string>

namespace ms::serve {

const std::string& studio_page();

}  // namespace ms::serve
