// A full disk and a read-only run directory, for real: the motionstream binary runs on a
// small tmpfs mounted in a private mount namespace (unshare): within a new user namespace
// where unprivileged ones are on, so no privilege is needed, or as root (CI). A failed checkpoint or output write
// must stop the command with a message naming the file and the reason, leave every
// earlier file byte for byte as it was, and leave a run that resumes once there is room.
#include <gtest/gtest.h>

#include <fstream>

#include <nlohmann/json.hpp>

#include "src/util/files.h"
#include "src/util/npy.h"
#include "tests/test_support.h"

namespace ms {
namespace {

namespace fs = std::filesystem;

// How the scripts get a private mount namespace in which they may mount a tmpfs: as root
// of a new user namespace where unprivileged ones are on, or, as root (CI), a mount
// namespace alone. "" where neither works.
const std::string& namespace_launcher() {
  static const std::string launcher = [] {
    for (const std::string candidate : {"unshare --user --map-root-user --mount", "unshare --mount"})
      if (std::system((candidate + " sh -c 'mount -t tmpfs tmpfs /mnt' 2>/dev/null").c_str()) == 0) return candidate;
    return std::string();
  }();
  return launcher;
}
const char* const kNoNamespace =
    "no private mount namespace for a tmpfs: unprivileged user namespaces are off (unshare --user fails) and this "
    "is not root";

std::string text_of(const fs::path& file) { return fs::exists(file) ? read_file(file) : "(missing " + file.string() + ")"; }

// The line of `text` holding `needle` ("" when none).
std::string line_with(const std::string& text, const std::string& needle) {
  const size_t at = text.find(needle);
  if (at == std::string::npos) return "";
  const size_t start = text.rfind('\n', at) == std::string::npos ? 0 : text.rfind('\n', at) + 1;
  return text.substr(start, text.find('\n', at) - start);
}

// Runs `script` (sh) as root of a fresh user and mount namespace with $1 the binary and
// $2 the scratch folder; its exit code.
int run_in_namespace(const fs::path& scratch, const std::string& script) {
  const fs::path file = scratch / "faults.sh";
  std::ofstream(file) << "set -u\nms=\"$1\"; w=\"$2\"; m=\"$w/mnt\"\nmkdir -p \"$m\"\n"
                         "mount -t tmpfs -o size=24m tmpfs \"$m\" || exit 77\n"
                         "sums() { (cd \"$1\" && find . -type f | sort | xargs sha256sum); }\n"
                         "fill() { avail=$(df --output=avail -k \"$m\" | tail -n 1); "
                         "dd if=/dev/zero of=\"$m/filler\" bs=1024 count=$((avail - $1)) 2>/dev/null; }\n"
                      << script;
  const std::string command = namespace_launcher() + " sh '" + file.string() + "' '" +
                              test::binary_path() + "' '" + scratch.string() + "' > '" +
                              (scratch / "script.log").string() + "' 2>&1";
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(DiskFaultsCli, AFullDiskOrAReadOnlyRunDirectoryStopsTrainingAndKeepsEveryCheckpoint) {
  if (namespace_launcher().empty()) GTEST_SKIP() << kNoNamespace;
  test::ScratchDir dir("disk_faults");
  ASSERT_EQ(test::run_cli("synth --out " + (dir / "data").string() + " --clips 24 --sequences 0 --seed 5").exit_code, 0);
  const std::string train = "train tokenizer --set data.root=" + (dir / "data").string() +
                            " --set train.tokenizer.checkpoint_every=3 --set train.tokenizer.validate_every=100"
                            " --set train.tokenizer.log_every=1 --set train.tokenizer.warmup_steps=1";
  const auto first = test::run_cli(train + " --run-dir " + (dir / "run").string() + " --set train.tokenizer.steps=3");
  ASSERT_EQ(first.exit_code, 0) << first.output;

  const std::string resume = "\"$ms\" " + train + " --resume --run-dir \"$m/run\" --set train.tokenizer.steps=";
  const int rc = run_in_namespace(dir.path(),
      "cp -a \"$w/run\" \"$m/run\"\nsums \"$m/run\" > \"$w/before_full.sums\"\n"
      // 1. The disk fills up: 256 KiB left, room for the log lines, not for a checkpoint.
      "fill 256\n" + resume + "6 > \"$w/full.log\" 2>&1; echo $? > \"$w/full.rc\"\n"
      "sums \"$m/run\" > \"$w/after_full.sums\"\n"
      "ls -a \"$m/run/tokenizer/checkpoints\" > \"$w/after_full.ls\"\n"
      "rm \"$m/filler\"\n" + resume + "6 > \"$w/resumed.log\" 2>&1; echo $? > \"$w/resumed.rc\"\n"
      "ls \"$m/run/tokenizer/checkpoints\" > \"$w/resumed.ls\"\n"
      // 2. The run directory turns read-only.
      "sums \"$m/run\" > \"$w/before_ro.sums\"\n"
      "mount -o remount,ro \"$m\" || exit 78\n" + resume + "9 > \"$w/ro.log\" 2>&1; echo $? > \"$w/ro.rc\"\n"
      "sums \"$m/run\" > \"$w/after_ro.sums\"\n");
  ASSERT_NE(rc, 77) << "tmpfs could not be mounted: " << text_of(dir / "script.log");
  ASSERT_EQ(rc, 0) << text_of(dir / "script.log");

  // The full disk: exit code 1 and a message naming the checkpoint, the reason and the
  // checkpoint a resume starts from; that checkpoint is untouched and no temporary is left.
  const std::string full = text_of(dir / "full.log");
  EXPECT_EQ(text_of(dir / "full.rc"), "1\n") << full;
  EXPECT_NE(full.find("step_00000006.pt: cannot write: No space left on device (nothing was written)"), std::string::npos) << full;
  EXPECT_NE(full.find("the newest complete checkpoint, step_00000003.pt, is intact"), std::string::npos) << full;
  EXPECT_EQ(text_of(dir / "after_full.ls"), ".\n..\nstep_00000003.pt\n");
  const std::string step3 = line_with(text_of(dir / "before_full.sums"), "step_00000003.pt");
  ASSERT_FALSE(step3.empty()) << text_of(dir / "before_full.sums");
  EXPECT_EQ(line_with(text_of(dir / "after_full.sums"), "step_00000003.pt"), step3);
  // Freed space: the same command resumes from step 3 and finishes.
  EXPECT_EQ(text_of(dir / "resumed.rc"), "0\n") << text_of(dir / "resumed.log");
  EXPECT_NE(text_of(dir / "resumed.log").find("step_00000003.pt"), std::string::npos) << text_of(dir / "resumed.log");
  EXPECT_EQ(text_of(dir / "resumed.ls"), "step_00000003.pt\nstep_00000006.pt\n");

  // Read-only: exit code 1, the reason named, not one byte changed.
  const std::string read_only = text_of(dir / "ro.log");
  EXPECT_EQ(text_of(dir / "ro.rc"), "1\n") << read_only;
  EXPECT_NE(read_only.find("Read-only file system"), std::string::npos) << read_only;
  EXPECT_EQ(text_of(dir / "after_ro.sums"), text_of(dir / "before_ro.sums"));
}

TEST(DiskFaultsCli, AnOutputWriteOnAFullDiskKeepsThePreviousOutput) {
  if (namespace_launcher().empty()) GTEST_SKIP() << kNoNamespace;
  test::ScratchDir dir("disk_faults_output");
  ASSERT_EQ(test::run_cli("synth --out " + (dir / "data").string() + " --clips 24 --sequences 0 --seed 5").exit_code, 0);
  const std::string pack = "\"$ms\" data pack --root \"$w/data\" --out \"$m/data.h5\"";
  const int rc = run_in_namespace(dir.path(),
      pack + " > \"$w/first.log\" 2>&1 || exit 79\n"
      "sha256sum \"$m/data.h5\" > \"$w/before.sum\"\n"
      "fill 64\n" + pack + " > \"$w/full.log\" 2>&1; echo $? > \"$w/full.rc\"\n"
      "sha256sum \"$m/data.h5\" > \"$w/after.sum\"\nls -a \"$m\" > \"$w/after.ls\"\n");
  ASSERT_EQ(rc, 0) << text_of(dir / "script.log") << text_of(dir / "first.log");
  const std::string full = text_of(dir / "full.log");
  EXPECT_EQ(text_of(dir / "full.rc"), "1\n") << full;
  EXPECT_NE(full.find("data.h5"), std::string::npos) << full;
  EXPECT_NE(full.find("(the previous file is unchanged)"), std::string::npos) << full;
  EXPECT_EQ(text_of(dir / "after.sum"), text_of(dir / "before.sum"));
  EXPECT_EQ(text_of(dir / "after.ls"), ".\n..\ndata.h5\nfiller\n");  // no temporary left
}

// `stream` on a disk that fills while it streams: exit code 1 and a message naming the file
// and the reason; the files of the instructions before stay readable.
TEST(DiskFaultsCli, AStreamThatFillsTheDiskStopsNamingItsFile) {
  if (namespace_launcher().empty()) GTEST_SKIP() << kNoNamespace;
  test::ScratchDir dir("disk_faults_stream");
  std::ofstream(dir / "prompts.txt") << "a person walks forward | 2\n" << "a person waves | 9\n";
  const int rc = run_in_namespace(dir.path(),
      // Room for the first instruction's frames (40 × 263 floats and their joints), not the second's.
      "fill 160\n\"$ms\" stream --random-weights --prompts \"$w/prompts.txt\" --out \"$m/out\" > \"$w/full.log\" 2>&1; "
      "echo $? > \"$w/full.rc\"\nls \"$m/out\" > \"$w/after.ls\"\n"
      "head -c 128 \"$m/out/joints.npy.partial\" > \"$w/joints_header\" 2>/dev/null\n");
  ASSERT_EQ(rc, 0) << text_of(dir / "script.log");
  const std::string full = text_of(dir / "full.log");
  EXPECT_EQ(text_of(dir / "full.rc"), "1\n") << full;
  EXPECT_NE(full.find(".partial: cannot write: No space left on device"), std::string::npos) << full;
  EXPECT_NE(text_of(dir / "after.ls").find("motion.npy.partial"), std::string::npos) << text_of(dir / "after.ls");
  // The header as last flushed: the first instruction's 40 frames.
  EXPECT_NE(text_of(dir / "joints_header").find("'shape': (40, 22, 3)"), std::string::npos) << text_of(dir / "joints_header");
}

// A motion server whose disk fills: the session whose files cannot be written says so
// (files_failed, 507 for its downloads) and streams on; the server and a new session once
// there is room are unharmed.
TEST(DiskFaultsCli, AFullDiskStopsASessionsFilesNotItsStreamOrTheServer) {
  if (namespace_launcher().empty()) GTEST_SKIP() << kNoNamespace;
  if (test::run_cli("serve --help").exit_code != 0) GTEST_SKIP() << "built without the studio (no serve)";
  test::ScratchDir dir("disk_faults_serve");
  const int rc = run_in_namespace(dir.path(), R"SH(
"$ms" serve --random-weights --port 0 --lead 86400 --sessions-dir "$m/sessions" > "$w/serve.log" 2>&1 &
pid=$!
url=
for i in $(seq 600); do url=$(sed -n 's/^serving the studio at \(http[^ ]*\) .*/\1/p' "$w/serve.log"); [ -n "$url" ] && break; sleep 0.1; done
[ -n "$url" ] || exit 80
api=${url%/}/api
open() { curl -s -d '' "$api/sessions" | sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p'; }
post() { curl -s -o /dev/null -H 'Content-Type: application/json' -d "{\"text\": \"a person walks\", \"seconds\": $2}" "$api/sessions/$1/instructions"; }
finished() { for i in $(seq 600); do curl -s "$api/sessions/$1/state" | grep -q "\"finished\":$2" && return; sleep 0.1; done; }
a=$(open)
fill 160
post "$a" 2; post "$a" 9; finished "$a" 2
curl -s "$api/sessions/$a/state" > "$w/a_state.json"
curl -s -o "$w/a_download.json" -w '%{http_code}' "$api/sessions/$a/joints.npy" > "$w/a_download.code"
rm "$m/filler"
c=$(open); post "$c" 2; finished "$c" 1
curl -s -o "$w/c_joints.npy" -w '%{http_code}' "$api/sessions/$c/joints.npy" > "$w/c_download.code"
curl -s "$api/health" > "$w/health.json"
kill $pid; wait $pid
)SH");
  ASSERT_EQ(rc, 0) << text_of(dir / "script.log") << text_of(dir / "serve.log");
  const auto a = nlohmann::json::parse(text_of(dir / "a_state.json"), nullptr, false);
  ASSERT_TRUE(a.is_object()) << text_of(dir / "a_state.json") << text_of(dir / "serve.log");
  EXPECT_EQ(a["finished"], 2) << a;  // both instructions streamed
  EXPECT_EQ(a["frames"], 220) << a;  // 2 s + 9 s at 20 fps
  ASSERT_TRUE(a["files_error"].is_string()) << a;
  EXPECT_NE(a["files_error"].get<std::string>().find("No space left on device"), std::string::npos) << a;
  EXPECT_EQ(text_of(dir / "a_download.code"), "507");
  EXPECT_NE(text_of(dir / "a_download.json").find("the session's files stopped"), std::string::npos);
  EXPECT_EQ(text_of(dir / "c_download.code"), "200");
  EXPECT_EQ(read_npy<float>(dir / "c_joints.npy").shape, (std::vector<int64_t>{40, 22, 3}));
  EXPECT_NE(text_of(dir / "health.json").find("\"ok\":true"), std::string::npos) << text_of(dir / "health.json");
}

}  // namespace
}  // namespace ms
