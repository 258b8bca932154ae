// The commit this binary was built from (12 hex digits, with "+" when the tree had
// changes against it; "unknown" outside a git checkout), so that results name the code
// that made them (eval's JSON, benchmark reports, sweep reports).
#pragma once

namespace ms {

const char* build_commit();

}  // namespace ms
