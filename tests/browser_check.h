// Opening a page in a real browser from a test: tests/browser/check_page.js drives
// headless Chromium (Debian's `chromium`, through playwright-core from npm, both
// installed by scripts/setup.sh) and reports console errors, element counts and how
// much of the screenshot is drawn.
#pragma once
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tests/test_support.h"

namespace ms::test {

// Why no browser can run here ("" when one can): the skip message of a browser test.
inline std::string browser_missing() {
  namespace fs = std::filesystem;
  const char* chromium = std::getenv("CHROMIUM");
  if (!fs::exists(chromium && *chromium ? chromium : "/usr/bin/chromium"))
    return "no chromium (scripts/setup.sh installs Debian's; or set CHROMIUM)";
  if (!fs::exists(source_dir() / "tests" / "browser" / "node_modules" / "playwright-core"))
    return "no playwright-core (scripts/setup.sh runs npm ci in tests/browser)";
  if (std::system("command -v node > /dev/null 2>&1") != 0) return "no node";
  return "";
}

// The one-line JSON report of the node script tests/browser/`script` run with
// `arguments` (each shell-quoted here). A failure to run it fails the calling test and
// returns null.
inline nlohmann::json run_browser_script(const std::string& script, const std::vector<std::string>& arguments) {
  std::string cmd = "node '" + (source_dir() / "tests" / "browser" / script).string() + "'";
  for (const auto& a : arguments) cmd += " '" + a + "'";
  FILE* pipe = popen((cmd + " 2>&1").c_str(), "r");
  std::string output;
  char buf[4096];
  for (size_t n; (n = fread(buf, 1, sizeof buf, pipe)) > 0;) output.append(buf, n);
  const int status = pclose(pipe);
  const auto report = nlohmann::json::parse(output, nullptr, false);
  if (status != 0 || report.is_discarded()) {
    ADD_FAILURE() << cmd << " failed:\n" << output;
    return nullptr;
  }
  return report;
}

// check_page.js's report of `page` (a file or URL); `options` are its other arguments.
inline nlohmann::json check_page(const std::string& page, std::vector<std::string> options) {
  options.insert(options.begin(), {"--page", page});
  return run_browser_script("check_page.js", options);
}

}  // namespace ms::test
