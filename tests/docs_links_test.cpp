// Links that hold: every relative link and #anchor in README.md and docs/ points at an
// existing file and heading, every repository path the docs write in backticks exists, and
// every file, docs section or README section a code comment cites exists. The checker is
// tested first on a small tree with known breakages, so that a checker finding nothing
// cannot pass for docs with nothing broken.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "tests/test_support.h"

namespace fs = std::filesystem;

namespace {

std::string read_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

void write_file(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  ASSERT_TRUE(out.good()) << path;
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// The lines of a Markdown file outside fenced code blocks, with their numbers.
std::vector<std::pair<int, std::string>> prose_lines(const fs::path& md) {
  std::vector<std::pair<int, std::string>> prose;
  bool in_fence = false;
  int number = 0;
  for (const std::string& line : lines_of(read_text(md))) {
    ++number;
    const size_t start = line.find_first_not_of(' ');
    if (start != std::string::npos && line.compare(start, 3, "```") == 0) {
      in_fence = !in_fence;
      continue;
    }
    if (!in_fence) prose.emplace_back(number, line);
  }
  return prose;
}

// GitHub's anchor of a heading: lower case, punctuation dropped (letters, digits, '-',
// '_' and non-ASCII bytes kept), each space a '-'.
std::string slug(const std::string& heading) {
  std::string out;
  for (const unsigned char c : heading) {
    if (c >= 0x80 || std::isalnum(c) || c == '-' || c == '_')
      out += static_cast<char>(c >= 0x80 ? c : std::tolower(c));
    else if (c == ' ')
      out += '-';
  }
  return out;
}

// The headings of a Markdown file and their anchors (a repeated anchor gets -1, -2, ...).
struct Headings {
  std::set<std::string> texts;
  std::set<std::string> anchors;
};

Headings headings_of(const fs::path& md) {
  static const std::regex atx(R"(^#{1,6}\s+(.*?)\s*#*\s*$)");
  Headings headings;
  std::map<std::string, int> seen;
  for (const auto& [number, line] : prose_lines(md)) {
    std::smatch m;
    if (!std::regex_match(line, m, atx)) continue;
    std::string text = m[1];
    headings.texts.insert(text);
    const std::string base = slug(text);
    const int repeats = seen[base]++;
    headings.anchors.insert(repeats == 0 ? base : base + "-" + std::to_string(repeats));
  }
  return headings;
}

// What the checks found: a message per broken reference, and how many they checked.
struct Findings {
  std::vector<std::string> broken;
  int checked = 0;
  std::map<fs::path, Headings> headings;  // of each Markdown file cited so far, read once
};

// A cited heading: an exact heading text or an anchor, of a Markdown file that exists.
void check_heading(const fs::path& md, const std::string& heading, bool is_anchor, const std::string& where,
                   Findings& findings) {
  auto cached = findings.headings.find(md);
  if (cached == findings.headings.end()) cached = findings.headings.emplace(md, headings_of(md)).first;
  const Headings& headings = cached->second;
  const bool found = is_anchor ? headings.anchors.count(heading) > 0 : headings.texts.count(heading) > 0;
  if (!found)
    findings.broken.push_back(where + ": " + md.filename().string() + " has no heading " +
                              (is_anchor ? "#" + heading : "\"" + heading + "\""));
}

// Every [text](target) of the Markdown files whose target is inside the repository.
void check_links(const fs::path& root, const std::vector<fs::path>& markdown, Findings& findings) {
  static const std::regex link(R"(!?\[[^\]]*\]\(([^)\s]+)(?:\s+"[^"]*")?\))");
  for (const fs::path& md : markdown) {
    for (const auto& [number, line] : prose_lines(md)) {
      for (std::sregex_iterator it(line.begin(), line.end(), link), end; it != end; ++it) {
        const std::string target = (*it)[1];
        if (target.find("://") != std::string::npos || target.rfind("mailto:", 0) == 0) continue;
        ++findings.checked;
        const std::string where = fs::relative(md, root).string() + ":" + std::to_string(number);
        const size_t hash = target.find('#');
        const std::string path_part = target.substr(0, hash);
        const fs::path resolved = path_part.empty() ? md : (md.parent_path() / path_part).lexically_normal();
        if (!fs::exists(resolved)) {
          findings.broken.push_back(where + ": " + target + " does not exist");
          continue;
        }
        if (hash != std::string::npos) check_heading(resolved, target.substr(hash + 1), true, where, findings);
      }
    }
  }
}

// The repository's own top-level folders: a path that starts with one of them is a file
// of the repository, which must exist.
const std::regex& repository_path() {
  static const std::regex path(
      R"((?:^|[\s(`'"])((?:src|train|eval|tests|scripts|configs|experiments|docs|cmake|\.ci)/[A-Za-z0-9_./+-]*))");
  return path;
}

// A path with a placeholder in it (tests/fuzz/<name>_fuzz.cpp, experiments/NAME.yaml) is a
// pattern, not a file.
bool is_pattern(const std::string& path, const std::string& after) {
  if (!after.empty() && std::string("<{*[").find(after[0]) != std::string::npos) return true;
  static const std::regex placeholder(R"((^|/)(?!README\b)[A-Z][A-Z_]*(\.|/|$))");
  return std::regex_search(path, placeholder);
}

void check_path(const fs::path& root, std::string path, const std::string& after, const std::string& where,
                Findings& findings) {
  while (!path.empty() && (path.back() == '.' || path.back() == ',')) path.pop_back();
  if (is_pattern(path, after)) return;
  ++findings.checked;
  if (!fs::exists(root / path)) findings.broken.push_back(where + ": " + path + " does not exist");
}

// Every `repository/path` written in a code span of the Markdown files.
void check_code_span_paths(const fs::path& root, const std::vector<fs::path>& markdown, Findings& findings) {
  static const std::regex code_span(R"(`([^`]+)`)");
  for (const fs::path& md : markdown) {
    for (const auto& [number, line] : prose_lines(md)) {
      for (std::sregex_iterator it(line.begin(), line.end(), code_span), end; it != end; ++it) {
        const std::string span = (*it)[1];
        std::smatch m;
        if (!std::regex_search(span, m, repository_path()) || m.position(1) != 0) continue;
        check_path(root, m[1], m.suffix(), fs::relative(md, root).string() + ":" + std::to_string(number), findings);
      }
    }
  }
}

// The comment of a source line: after // in C++ and JavaScript (outside string literals,
// raw ones on one line included), after # elsewhere.
std::string comment_of(const std::string& line, bool slashes) {
  if (!slashes) {
    const size_t at = line.find('#');
    return at == std::string::npos ? "" : line.substr(at + 1);
  }
  for (size_t i = 0; i < line.size(); ++i) {
    if (line.compare(i, 2, "//") == 0) return line.substr(i + 2);
    if (line.compare(i, 2, "R\"") == 0) {
      const size_t open = line.find('(', i);
      if (open == std::string::npos) return "";
      i = line.find(")" + line.substr(i + 2, open - i - 2) + "\"", open);
      if (i == std::string::npos) return "";
    } else if (line[i] == '"' || line[i] == '\'') {
      const char quote = line[i];
      for (++i; i < line.size() && line[i] != quote; ++i)
        if (line[i] == '\\') ++i;
    }
  }
  return "";
}

// In every comment of the given sources: the repository files it names, the docs sections
// it cites (a docs file followed by a comma and a quoted heading, or by #anchor) and the
// README sections (README or the README's, then a quoted heading).
void check_comments(const fs::path& root, const std::vector<fs::path>& sources, Findings& findings) {
  static const std::regex docs_heading(R"re((docs/[A-Za-z0-9_./-]+\.md)(?:,\s*"([^"]+)"|#([A-Za-z0-9_-]+)))re");
  static const std::regex readme_heading(R"re(README(?:\.md|'s)?,?\s+"([^"]+)")re");
  for (const fs::path& source : sources) {
    const std::string ext = source.extension().string();
    const bool slashes = ext == ".h" || ext == ".cpp" || ext == ".js";
    int number = 0;
    for (const std::string& line : lines_of(read_text(source))) {
      ++number;
      const std::string comment = comment_of(line, slashes);
      if (comment.empty()) continue;
      const std::string where = fs::relative(source, root).string() + ":" + std::to_string(number);
      for (std::sregex_iterator it(comment.begin(), comment.end(), repository_path()), end; it != end; ++it)
        check_path(root, (*it)[1], it->suffix(), where, findings);
      for (std::sregex_iterator it(comment.begin(), comment.end(), docs_heading), end; it != end; ++it) {
        ++findings.checked;
        const fs::path md = root / (*it)[1].str();
        if (!fs::exists(md)) continue;  // already reported as a missing path
        const bool anchor = (*it)[3].matched;
        check_heading(md, anchor ? (*it)[3].str() : (*it)[2].str(), anchor, where, findings);
      }
      for (std::sregex_iterator it(comment.begin(), comment.end(), readme_heading), end; it != end; ++it) {
        ++findings.checked;
        check_heading(root / "README.md", (*it)[1], false, where, findings);
      }
    }
  }
}

std::vector<fs::path> markdown_of(const fs::path& root) {
  std::vector<fs::path> files{root / "README.md"};
  for (const auto& entry : fs::recursive_directory_iterator(root / "docs"))
    if (entry.path().extension() == ".md") files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  return files;
}

// The project's sources: code, scripts, CMake files and configs, without the generated or
// vendored trees beneath them (fixtures, fuzz corpora, node_modules).
std::vector<fs::path> sources_of(const fs::path& root) {
  static const std::set<std::string> extensions{".h", ".cpp", ".js", ".sh", ".cmake", ".yaml", ".sbatch", ".py"};
  static const std::set<std::string> skipped{"fixtures", "corpus", "node_modules"};
  std::vector<fs::path> files{root / "CMakeLists.txt", root / ".ci" / "run"};
  for (const char* folder : {"src", "train", "eval", "tests", "scripts", "cmake", "configs", "experiments"}) {
    for (auto it = fs::recursive_directory_iterator(root / folder); it != fs::recursive_directory_iterator(); ++it) {
      if (it->is_directory() && skipped.count(it->path().filename().string())) {
        it.disable_recursion_pending();
        continue;
      }
      if (it->is_regular_file() && extensions.count(it->path().extension().string())) files.push_back(it->path());
    }
  }
  std::sort(files.begin(), files.end());
  return files;
}

std::string listed(const std::vector<std::string>& broken) {
  std::string text;
  for (const std::string& b : broken) text += "\n  " + b;
  return text;
}

TEST(DocsLinks, AnchorsAreGitHubsSlugs) {
  EXPECT_EQ(slug("Sample data for the tests"), "sample-data-for-the-tests");
  EXPECT_EQ(slug("Debian with root: `scripts/setup.sh`"), "debian-with-root-scriptssetupsh");
  EXPECT_EQ(slug("Dependencies and the versions tested"), "dependencies-and-the-versions-tested");
  EXPECT_EQ(slug("Text-to-motion (T2M) protocol"), "text-to-motion-t2m-protocol");
}

TEST(DocsLinks, TheCheckerFindsEveryKindOfBreakage) {
  ms::test::ScratchDir scratch("docs_links");
  const fs::path root = scratch.path();
  fs::create_directories(root / "docs");
  fs::create_directories(root / "src");
  write_file(root / "README.md",
                       "# Title\n\n## Two commands\n\nSee [a](docs/a.md#first-part), [b](docs/a.md#missing),\n"
                       "[c](docs/gone.md), [web](https://example.org/x.md) and `src/kept.h`, `src/lost.h`,\n"
                       "`tests/fuzz/<name>_fuzz.cpp`, `experiments/NAME.yaml`.\n"
                       "```\n[not a link](nowhere.md)\n```\n");
  write_file(root / "docs" / "a.md", "# A\n\n## First part\n\n## First part\n\n[self](#first-part-1)\n");
  write_file(root / "src" / "kept.h",
                       "// See docs/a.md, \"First part\" and docs/a.md, \"Second part\", README \"Two commands\",\n"
                       "// the README's \"Layout\", src/kept.h and src/gone.cpp.\nint x;  // docs/a.md#first-part\n");

  Findings findings;
  const std::vector<fs::path> markdown{root / "README.md", root / "docs" / "a.md"};
  check_links(root, markdown, findings);
  check_code_span_paths(root, markdown, findings);
  check_comments(root, {root / "src" / "kept.h"}, findings);

  const std::vector<std::string> expected{
      "README.md:5: a.md has no heading #missing",
      "README.md:6: docs/gone.md does not exist",
      "README.md:6: src/lost.h does not exist",
      "src/kept.h:1: a.md has no heading \"Second part\"",
      "src/kept.h:2: src/gone.cpp does not exist",
      "src/kept.h:2: README.md has no heading \"Layout\"",
  };
  EXPECT_EQ(findings.broken, expected) << listed(findings.broken);
  // Links: 3 in the README (the web one skipped), 1 in a.md; paths: 2 in the docs' code
  // spans (the two patterns skipped), 5 in the comments; cited headings: 3 of a.md,
  // 2 of the README.
  EXPECT_EQ(findings.checked, 4 + 2 + 5 + 3 + 2);
}

TEST(DocsLinks, EveryLinkAnchorAndPathOfTheDocsResolves) {
  const fs::path root = ms::test::source_dir();
  Findings findings;
  const std::vector<fs::path> markdown = markdown_of(root);
  check_links(root, markdown, findings);
  check_code_span_paths(root, markdown, findings);
  std::cout << "[ checked  ] " << findings.checked << " links and paths in README.md and docs/\n";
  EXPECT_TRUE(findings.broken.empty()) << listed(findings.broken);
  EXPECT_GT(findings.checked, 100);  // the docs link into each other and name their files
}

TEST(DocsLinks, EveryFileAndSectionACodeCommentCitesExists) {
  const fs::path root = ms::test::source_dir();
  Findings findings;
  check_comments(root, sources_of(root), findings);
  std::cout << "[ checked  ] " << findings.checked << " files and sections cited by code comments\n";
  EXPECT_TRUE(findings.broken.empty()) << listed(findings.broken);
  EXPECT_GT(findings.checked, 100);
}

}  // namespace
