// CLIP BPE tokenizer (src/text/clip_tokenizer.h) against CLIP's own ids.
//
// Provenance of the expected ids: "a photo of a cat" is the example published in the Hugging
// Face CLIP docs; every other list was produced by scripts/clip_reference_tokenize.py (an
// independent Python implementation of openai/CLIP simple_tokenizer.py with the `regex` module
// and html.unescape, without ftfy, which is not installed) on the same merges file. The ftfy
// stand-in is tested by equalities instead, since the reference cannot run ftfy.
#include "src/text/clip_tokenizer.h"

#include <zlib.h>

#include <fstream>
#include <memory>
#include <thread>
#include <string>
#include <vector>

#include "src/util/error.h"
#include "tests/test_support.h"

namespace {

using ms::text::ClipTokenizer;
using Ids = std::vector<int64_t>;

// CLIP's merges file, in the sample data.
constexpr const char* kMerges = "clip/clip/bpe_simple_vocab_16e6.txt.gz";

std::string merges_path() { return (ms::test::sample_data_dir() / kMerges).string(); }

const ClipTokenizer& clip() {
  static const ClipTokenizer tokenizer = ClipTokenizer::load(merges_path());
  return tokenizer;
}

// The message of the DataError `load(path)` throws ("" when it does not throw).
std::string load_error(const std::string& path) {
  try {
    ClipTokenizer::load(path);
  } catch (const ms::DataError& e) {
    return e.what();
  }
  return "";
}

void write_gzip(const std::string& path, const std::string& text) {
  gzFile f = gzopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(gzwrite(f, text.data(), static_cast<unsigned>(text.size())), static_cast<int>(text.size()));
  gzclose(f);
}

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_bytes(const std::string& path, const std::string& bytes) { std::ofstream(path, std::ios::binary) << bytes; }

// A header and 48894 valid merges ("a b": both halves are byte tokens), with `line` replaced.
std::string synthetic_merges(int line_number, const std::string& line) {
  std::string text = "#version: 0.2\n";
  for (int n = 2; n < 2 + ClipTokenizer::kMerges; ++n) text += (n == line_number ? line : std::string("a b")) + "\n";
  return text;
}

TEST(ClipTokenizer, VocabularyLayoutMatchesClip) {
  MS_SAMPLE_DATA_OR_SKIP(kMerges);
  EXPECT_EQ(clip().vocab_size(), 49408);
  EXPECT_EQ(ClipTokenizer::kStartToken, 49406);
  EXPECT_EQ(ClipTokenizer::kEndToken, 49407);
  // 256 byte tokens, their </w> forms, 48894 merges in file order, then the two special tokens.
  EXPECT_EQ(clip().decode({0}), "!");         // first printable byte
  EXPECT_EQ(clip().decode({256}), "! ");      // "!</w>"
  EXPECT_EQ(clip().decode({512}), "in");      // merge on line 2: "i n"
  EXPECT_EQ(clip().decode({49405}), "jekyll ");  // merge on line 48895: "jeky ll</w>"
  EXPECT_EQ(clip().decode({49406}), "<|startoftext|>");
  EXPECT_EQ(clip().decode({49407}), "<|endoftext|>");
}

TEST(ClipTokenizer, PublishedExample) {
  MS_SAMPLE_DATA_OR_SKIP(kMerges);
  // Hugging Face CLIP docs: tokenizer("a photo of a cat") -> these input_ids.
  EXPECT_EQ(clip().tokenize("a photo of a cat"), (Ids{49406, 320, 1125, 539, 320, 2368, 49407}));
  EXPECT_EQ(clip().tokenize("A Photo Of A CAT"), (Ids{49406, 320, 1125, 539, 320, 2368, 49407}));
  EXPECT_EQ(clip().encode("a photo of a cat"), (Ids{320, 1125, 539, 320, 2368}));
}

TEST(ClipTokenizer, MatchesReferenceImplementation) {
  MS_SAMPLE_DATA_OR_SKIP(kMerges);
  // Ids from scripts/clip_reference_tokenize.py.
  const std::vector<std::pair<std::string, Ids>> cases = {
      {"walks forward, then stops!", {49406, 8192, 2342, 267, 1594, 9822, 256, 49407}},
      {"turns 180 degrees", {49406, 3185, 272, 279, 271, 8000, 49407}},  // \p{N}: one digit per piece
      {"the person's arm", {49406, 518, 2533, 568, 4793, 49407}},
      {"don't", {49406, 847, 713, 49407}},
      {"a   person\twalks  \t slowly ", {49406, 320, 2533, 8192, 9568, 49407}},
      {"café", {49406, 15304, 49407}},
      {"naïve", {49406, 1097, 35689, 563, 49407}},
      {"über", {49406, 6522, 1516, 49407}},
      {"動作", {49406, 47505, 243, 47466, 506, 49407}},
      {"fish &amp; chips", {49406, 2759, 261, 8855, 49407}},
      {"&amp;amp; &lt;3 &#39;hi&#39; &#x41;&#65 &nbsp;x", {49406, 261, 283, 274, 262, 1883, 262, 3894, 343, 49407}},
      {"&ampfoo &notit; &eacute;t&eacute; &bogus; &#0; &#128; &#99999999999;",
       {49406, 261, 23435, 126, 361, 585, 282, 3459, 39694, 261, 42907, 282, 39802, 6309, 39802, 49407}},
      {"I'LL WE'VE THEY'RE SHE'D I'M IT'S ISN'T",
       {49406, 328, 1342, 649, 1200, 889, 982, 1043, 1896, 328, 880, 585, 568, 2923, 713, 49407}},
      // Python's lower(): final sigma, and İ -> "i\u0307".
      {"ΟΔΟΣ ΣΑ İstanbul",
       {49406, 138, 123, 138, 112, 138, 123, 139, 480, 139, 225, 138, 365, 328, 16384, 11231, 49407}},
      {"<|startoftext|>hello<|endoftext|>", {49406, 49406, 3306, 49407, 49407}},
      {"🙂 x½y", {49406, 14860, 343, 33613, 344, 49407}},
      // Invalid UTF-8: each maximal invalid subpart is U+FFFD (39802), as decode(errors="replace").
      {"bad \xFF utf8 \xE2\x82 end", {49406, 2103, 39802, 1419, 325, 279, 39802, 806, 49407}},
      {"", {49406, 49407}},
  };
  for (const auto& [text, ids] : cases) EXPECT_EQ(clip().tokenize(text), ids) << text;
}

TEST(ClipTokenizer, TruncatesToContextLengthKeepingTheEndToken) {
  MS_SAMPLE_DATA_OR_SKIP(kMerges);
  const std::string s =
      "a person walks forward then turns around and walks back to where they started, then jumps up and down "
      "three times, waves with the right hand";
  const std::string text = s + " and then " + s + " and then " + s;
  ASSERT_EQ(clip().encode(text).size(), 88u);  // reference script
  const Ids expected = {
      49406, 320,  2533, 8192,  2342, 1594, 3185, 1630, 537,  8192, 893,  531,  1234, 889,   2760, 267,
      1594,  18911, 705, 537,   1136, 2097, 1661, 267,  7882, 593,  518,  1155, 2463, 537,   1594, 320,
      2533,  8192, 2342, 1594,  3185, 1630, 537,  8192, 893,  531,  1234, 889,  2760, 267,   1594, 18911,
      705,   537,  1136, 2097,  1661, 267,  7882, 593,  518,  1155, 2463, 537,  1594, 320,   2533, 8192,
      2342,  1594, 3185, 1630,  537,  8192, 893,  531,  1234, 889,  2760, 267,  49407};
  EXPECT_EQ(clip().tokenize(text), expected);
  EXPECT_EQ(clip().tokenize(text, 10), (Ids{49406, 320, 2533, 8192, 2342, 1594, 3185, 1630, 537, 49407}));
  EXPECT_THROW(clip().tokenize(text, 77, /*truncate=*/false), ms::DataError);
  EXPECT_EQ(clip().tokenize("a photo of a cat", 7, false).size(), 7u);  // exactly fits
  EXPECT_THROW(clip().tokenize("x", 1), std::invalid_argument);
}

TEST(ClipTokenizer, FtfyStandIn) {
  MS_SAMPLE_DATA_OR_SKIP(kMerges);
  // What ftfy.fix_text does before CLIP sees the text; the reference script cannot run it.
  auto same = [](const std::string& a, const std::string& b) { EXPECT_EQ(clip().encode(a), clip().encode(b)) << a; };
  same("the person’s arm", "the person's arm");  // uncurl_quotes
  same("it&rsquo;s", "it's");                    // entity, then uncurled (ftfy unescapes first)
  same("“quoted”", "\"quoted\"");
  same("ﬁsh ﬂip", "fish flip");                  // fix_latin_ligatures
  same("ＬＯＵＤ　ＮＯＩＳＥＳ", "loud noises");    // fix_character_width
  same("cafe\xCC\x81", "café");                   // NFC
  same("\xEF\xBB\xBFhello", "hello");             // remove_control_chars (BOM)
  EXPECT_EQ(clip().encode("the person's arm"), (Ids{518, 2533, 568, 4793}));
}

TEST(ClipTokenizer, CleaningCollapsesUnicodeWhitespaceAndLowerCases) {
  EXPECT_EQ(ClipTokenizer::clean_text("  A\u00A0\u2003B\n\tC\u3000 "), "a b c");
  EXPECT_EQ(ClipTokenizer::clean_text("&nbsp;Über&amp;amp;Ωmega&#x20;"), "über&ωmega");
  EXPECT_EQ(ClipTokenizer::clean_text("ΟΔΟΣ ΣΑ"), "\u03BF\u03B4\u03BF\u03C2 \u03C3\u03B1");  // final sigma
}

TEST(ClipTokenizer, DecodeInvertsEncodeOnCleanedText) {
  MS_SAMPLE_DATA_OR_SKIP(kMerges);
  for (const std::string text : {"a photo of a cat", "A Person  WALKS\tforward", "naïve café über 動作"}) {
    EXPECT_EQ(clip().decode(clip().encode(text)), ClipTokenizer::clean_text(text) + " ") << text;
  }
  // Each piece gets its own </w>, so punctuation comes back space-separated.
  EXPECT_EQ(clip().decode(clip().encode("walks forward, then stops!")), "walks forward , then stops ! ");
  EXPECT_EQ(clip().decode(clip().tokenize("hi")), "<|startoftext|>hi <|endoftext|>");
  EXPECT_THROW(clip().decode({49408}), ms::DataError);
  EXPECT_THROW(clip().decode({-1}), ms::DataError);
}

TEST(ClipTokenizer, CopiesShareTheVocabularyOutliveTheOriginalAndEncodeConcurrently) {
  MS_SAMPLE_DATA_OR_SKIP(kMerges);
  auto original = std::make_unique<ClipTokenizer>(ClipTokenizer::load(merges_path()));
  const ClipTokenizer copy = *original;
  original.reset();  // the copy holds the vocabulary (and cache) on its own
  EXPECT_EQ(copy.encode("a photo of a cat"), (Ids{320, 1125, 539, 320, 2368}));
  EXPECT_EQ(copy.vocab_size(), 49408);
  // One shared cache, several threads: every thread gets the single-threaded answer.
  const std::vector<std::string> texts = {"a person walks forward", "then turns left", "naïve café über 動作",
                                          "jumps twice!", "the person's arm"};
  std::vector<Ids> expected;
  for (const auto& t : texts) expected.push_back(clip().encode(t));
  std::vector<std::thread> threads;
  std::vector<int> mismatches(4, 0);
  for (size_t t = 0; t < mismatches.size(); ++t)
    threads.emplace_back([&, t] {
      for (int round = 0; round < 50; ++round)
        for (size_t i = 0; i < texts.size(); ++i) mismatches[t] += copy.encode(texts[i]) != expected[i];
    });
  for (auto& thread : threads) thread.join();
  EXPECT_EQ(mismatches, std::vector<int>(4, 0));
}

TEST(ClipTokenizer, BadMergesFilesAreDataErrorsNamingTheFile) {
  MS_SAMPLE_DATA_OR_SKIP(kMerges);
  ms::test::ScratchDir dir("clip_merges");
  const std::string missing = (dir / "missing.txt.gz").string();
  EXPECT_NE(load_error(missing).find(missing), std::string::npos);

  const std::string plain = (dir / "plain.txt.gz").string();
  write_bytes(plain, synthetic_merges(0, ""));
  EXPECT_NE(load_error(plain).find(plain + ": not a gzip file"), std::string::npos) << load_error(plain);

  const std::string truncated = (dir / "truncated.txt.gz").string();
  write_bytes(truncated, read_bytes(merges_path()).substr(0, 4000));
  EXPECT_NE(load_error(truncated).find(truncated + ": truncated"), std::string::npos) << load_error(truncated);

  const std::string corrupt = (dir / "corrupt.txt.gz").string();
  std::string bytes = read_bytes(merges_path());
  for (size_t i = 2000; i < 2100; ++i) bytes[i] = static_cast<char>(bytes[i] ^ 0x5A);
  write_bytes(corrupt, bytes);
  EXPECT_NE(load_error(corrupt).find(corrupt + ": "), std::string::npos) << load_error(corrupt);

  const std::string short_file = (dir / "short.txt.gz").string();
  write_gzip(short_file, "#version: 0.2\ni n\nt h\n");
  EXPECT_NE(load_error(short_file).find(short_file + ": 4 lines"), std::string::npos) << load_error(short_file);

  const std::string three = (dir / "three.txt.gz").string();
  write_gzip(three, synthetic_merges(3, "a b c"));
  EXPECT_NE(load_error(three).find(three + ":3: expected a merge"), std::string::npos) << load_error(three);

  const std::string unknown = (dir / "unknown.txt.gz").string();
  write_gzip(unknown, synthetic_merges(7, "a qq"));
  EXPECT_NE(load_error(unknown).find(unknown + ":7: merge 'a qq'"), std::string::npos) << load_error(unknown);

  const std::string fine = (dir / "fine.txt.gz").string();
  write_gzip(fine, synthetic_merges(0, ""));
  EXPECT_EQ(load_error(fine), "");
}

TEST(ClipTokenizerCli, TokenizesEachLine) {
  MS_SAMPLE_DATA_OR_SKIP(kMerges);
  ms::test::ScratchDir dir("clip_cli");
  const std::string input = (dir / "captions.txt").string();
  write_bytes(input, "a photo of a cat\nwalks forward, then stops!\n\n");
  const auto r = ms::test::run_cli("text tokenize --merges '" + merges_path() + "' --file '" + input + "'");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output,
            "49406 320 1125 539 320 2368 49407\n"
            "49406 8192 2342 267 1594 9822 256 49407\n"
            "49406 49407\n");
}

TEST(ClipTokenizerCli, Errors) {
  MS_SAMPLE_DATA_OR_SKIP(kMerges);
  ms::test::ScratchDir dir("clip_cli_errors");
  const std::string input = (dir / "captions.txt").string();
  write_bytes(input, "a photo of a cat\n");
  const std::string missing = (dir / "nope.txt.gz").string();
  auto r = ms::test::run_cli("text tokenize --merges '" + missing + "' --file '" + input + "'");
  EXPECT_EQ(r.exit_code, ms::kExitData) << r.output;
  EXPECT_NE(r.output.find(missing), std::string::npos) << r.output;

  r = ms::test::run_cli("text tokenize --file '" + input + "'");
  EXPECT_EQ(r.exit_code, ms::kExitUsage) << r.output;
  EXPECT_NE(r.output.find("--merges"), std::string::npos) << r.output;

  const std::string no_input = (dir / "absent.txt").string();
  r = ms::test::run_cli("text tokenize --merges '" + merges_path() + "' --file '" + no_input + "'");
  EXPECT_EQ(r.exit_code, ms::kExitData) << r.output;
  EXPECT_NE(r.output.find(no_input), std::string::npos) << r.output;
}

}  // namespace
