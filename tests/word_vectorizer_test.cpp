// The T2M evaluator's text side: the pickle reader (on T2M's real GloVe vocabulary
// pickles and on pickles built byte by byte here), the POS classes and sentence
// preparation of word_vectorizer.py / Text2MotionDatasetV2, and load_glove.
#include "eval/word_vectorizer.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>

#include "eval/python_pickle.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/npy.h"
#include "tests/test_support.h"

namespace {

using namespace std::string_literals;  // "…"s keeps embedded NUL bytes
using ms::DataError;
using ms::eval::parse_pickle;
using ms::eval::PyValue;
using ms::eval::WordVectorizer;
using WV = ms::eval::WordVectorizer;

// The GloVe vocabulary pickles of the T2M evaluator, in the sample data.
constexpr const char* kGloveWords = "t2m_glove/glove/our_vab_words.pkl";
constexpr const char* kGloveIndex = "t2m_glove/glove/our_vab_idx.pkl";

std::filesystem::path glove_dir() { return ms::test::sample_data_dir() / "t2m_glove" / "glove"; }

// --- byte builders for hand-made pickles -------------------------------------------
std::string le(uint64_t v, int n) {
  std::string s;
  for (int k = 0; k < n; ++k) s += char((v >> (8 * k)) & 0xff);
  return s;
}
std::string binunicode(const std::string& s) { return "X" + le(s.size(), 4) + s; }
std::string binint(int32_t v) { return "J" + le(uint32_t(v), 4); }
std::string proto(int v) { return "\x80"s + char(v); }

// The message of the DataError `f` throws ("" and a test failure if none).
template <typename F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const DataError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no DataError";
  return "";
}
std::string parse_error(const std::string& bytes) { return error_of([&] { parse_pickle(bytes, "t.pkl"); }); }

PyValue str(const char* s) { return PyValue(std::string(s)); }
PyValue num(int64_t i) { return PyValue(i); }

// --- the real T2M pickles -----------------------------------------------------------

TEST(PythonPickle, ReadsRealGloveWordList) {
  MS_SAMPLE_DATA_OR_SKIP(kGloveWords);
  const PyValue v = ms::eval::read_pickle(glove_dir() / "our_vab_words.pkl");
  const auto* words = v.get_if<PyValue::List>();
  ASSERT_NE(words, nullptr) << v.type_name();
  ASSERT_EQ(words->size(), 4199u);
  const char* first[] = {"sos", "eos", "unk", "a", "man", "kick"};
  for (size_t i = 0; i < 6; ++i) EXPECT_EQ((*words)[i], str(first[i])) << i;
  for (const auto& w : *words) ASSERT_TRUE(w.is<std::string>());
}

TEST(PythonPickle, ReadsRealGloveIndexConsistentWithList) {
  MS_SAMPLE_DATA_OR_SKIP(kGloveWords, kGloveIndex);
  const PyValue words = ms::eval::read_pickle(glove_dir() / "our_vab_words.pkl");
  const PyValue idx = ms::eval::read_pickle(glove_dir() / "our_vab_idx.pkl");
  const auto& list = *words.get_if<PyValue::List>();
  const auto* dict = idx.get_if<PyValue::Dict>();
  ASSERT_NE(dict, nullptr) << idx.type_name();
  ASSERT_EQ(dict->size(), list.size());
  // The file stores the dict in list order: entry i is words[i] → i.
  for (size_t i = 0; i < list.size(); ++i) {
    ASSERT_EQ((*dict)[i].first, list[i]) << i;
    ASSERT_EQ((*dict)[i].second, num(int64_t(i))) << i;
  }
}

TEST(PythonPickle, RealFileCutShortIsTruncatedNotGarbage) {
  MS_SAMPLE_DATA_OR_SKIP(kGloveWords);
  const std::string bytes = ms::read_file(glove_dir() / "our_vab_words.pkl");
  for (size_t cut : {size_t(0), size_t(1), size_t(5), size_t(13), bytes.size() / 2, bytes.size() - 1}) {
    const std::string e = parse_error(bytes.substr(0, cut));
    EXPECT_TRUE(e.find("truncated") != std::string::npos || e.find("without STOP") != std::string::npos)
        << cut << ": " << e;
    EXPECT_NE(e.find("t.pkl"), std::string::npos) << e;
  }
}

// --- pickles written by Python (bytes generated once with CPython 3 pickle.dumps) ---

TEST(PythonPickle, Protocol4DictWithFrameMemoizeAndScalars) {
  // pickle.dumps({'a': [1, -2, 300, 70000, 2**40, 1.5, None, True, False, b'xy', (1, 2), ()],
  //               'b': 'café', 'c': (1, 2, 3, 4)}, protocol=4)
  const std::string bytes =
      "\x80\x04\x95\x57\x00\x00\x00\x00\x00\x00\x00\x7d\x94\x28\x8c\x01\x61\x94\x5d\x94\x28\x4b\x01\x4a\xfe\xff"
      "\xff\xff\x4d\x2c\x01\x4a\x70\x11\x01\x00\x8a\x06\x00\x00\x00\x00\x00\x01\x47\x3f\xf8\x00\x00\x00\x00\x00"
      "\x00\x4e\x88\x89\x43\x02\x78\x79\x94\x4b\x01\x4b\x02\x86\x94\x29\x65\x8c\x01\x62\x94\x8c\x05\x63\x61\x66"
      "\xc3\xa9\x94\x8c\x01\x63\x94\x28\x4b\x01\x4b\x02\x4b\x03\x4b\x04\x74\x94\x75\x2e"s;
  const PyValue a(PyValue::List{num(1), num(-2), num(300), num(70000), num(int64_t(1) << 40), PyValue(1.5),
                                PyValue(), PyValue(true), PyValue(false), PyValue(PyValue::Bytes{"xy"}),
                                PyValue(PyValue::Tuple{{num(1), num(2)}}), PyValue(PyValue::Tuple{})});
  const PyValue expected(PyValue::Dict{{str("a"), a},
                                       {str("b"), str("caf\xc3\xa9")},
                                       {str("c"), PyValue(PyValue::Tuple{{num(1), num(2), num(3), num(4)}})}});
  EXPECT_EQ(parse_pickle(bytes, "p4"), expected);
}

TEST(PythonPickle, Protocol2NestedContainersAndProtocol5) {
  // pickle.dumps({'k': (1,), 'l': [[], 'x']}, protocol=2): BINPUT, TUPLE1, nested lists.
  const std::string p2 =
      "\x80\x02\x7d\x71\x00\x28\x58\x01\x00\x00\x00\x6b\x71\x01\x4b\x01\x85\x71\x02\x58\x01\x00\x00\x00\x6c\x71"
      "\x03\x5d\x71\x04\x28\x5d\x71\x05\x58\x01\x00\x00\x00\x78\x71\x06\x65\x75\x2e"s;
  EXPECT_EQ(parse_pickle(p2, "p2"),
            PyValue(PyValue::Dict{{str("k"), PyValue(PyValue::Tuple{{num(1)}})},
                                  {str("l"), PyValue(PyValue::List{PyValue(PyValue::List{}), str("x")})}}));
  // pickle.dumps(['sos', 'eos', 'sos'], protocol=5): the repeated str is a BINGET.
  const std::string p5 =
      "\x80\x05\x95\x13\x00\x00\x00\x00\x00\x00\x00\x5d\x94\x28\x8c\x03\x73\x6f\x73\x94\x8c\x03\x65\x6f\x73\x94"
      "\x68\x01\x65\x2e"s;
  EXPECT_EQ(parse_pickle(p5, "p5"), PyValue(PyValue::List{str("sos"), str("eos"), str("sos")}));
}

TEST(PythonPickle, SharedListIsReadAfterItIsFilled) {
  // a = ['x']; pickle.dumps([a, a], protocol=4): `a` is memoized while still empty and
  // filled by APPEND afterwards; the BINGET must see it filled (reference semantics).
  const std::string bytes =
      "\x80\x04\x95\x0e\x00\x00\x00\x00\x00\x00\x00\x5d\x94\x28\x5d\x94\x8c\x01\x78\x94\x61\x68\x01\x65\x2e"s;
  const PyValue inner(PyValue::List{str("x")});
  EXPECT_EQ(parse_pickle(bytes, "shared"), PyValue(PyValue::List{inner, inner}));
}

// --- every supported opcode, built by hand ------------------------------------------

TEST(PythonPickle, ScalarOpcodes) {
  auto one = [](const std::string& body) { return parse_pickle(proto(2) + body + ".", "s"); };
  EXPECT_EQ(one("N"), PyValue());
  EXPECT_EQ(one("\x88"), PyValue(true));
  EXPECT_EQ(one("\x89"), PyValue(false));
  EXPECT_EQ(one(binint(-2)), num(-2));
  EXPECT_EQ(one(binint(INT32_MIN)), num(INT32_MIN));
  EXPECT_EQ(one("K\xff"), num(255));          // BININT1 is unsigned
  EXPECT_EQ(one("M\xff\xff"), num(65535));    // BININT2 is unsigned
  EXPECT_EQ(one("\x8a\x00"s), num(0));        // LONG1 of no bytes
  EXPECT_EQ(one("\x8a\x01\xff"), num(-1));
  EXPECT_EQ(one("\x8a\x02\x00\x80"s), num(-32768));
  EXPECT_EQ(one("\x8a\x08\xff\xff\xff\xff\xff\xff\xff\x7f"), num(INT64_MAX));
  EXPECT_EQ(one("\x8a\x08\x00\x00\x00\x00\x00\x00\x00\x80"s), num(INT64_MIN));
  // Sign padding past 8 bytes is allowed; a value past 64 bits (2**63) is not.
  EXPECT_EQ(one("\x8a\x09\xfe\xff\xff\xff\xff\xff\xff\xff\xff"), num(-2));
  EXPECT_NE(parse_error(proto(2) + "\x8a\x09\x00\x00\x00\x00\x00\x00\x00\x80\x00."s).find("64 bits"),
            std::string::npos);
  EXPECT_EQ(one("G\x3f\xf8\x00\x00\x00\x00\x00\x00"s), PyValue(1.5));  // big-endian double
  EXPECT_EQ(one("G\xc0\x00\x00\x00\x00\x00\x00\x00"s), PyValue(-2.0));
  EXPECT_EQ(one(binunicode("caf\xc3\xa9")), str("caf\xc3\xa9"));
  EXPECT_EQ(one("\x8c\x02hi"), str("hi"));                              // SHORT_BINUNICODE
  EXPECT_EQ(one("\x8d" + le(3, 8) + "abc"), str("abc"));                // BINUNICODE8
  EXPECT_EQ(one(binunicode("")), str(""));
  EXPECT_EQ(one("C\x02\x00\xff"s), PyValue(PyValue::Bytes{"\x00\xff"s}));  // SHORT_BINBYTES
  EXPECT_EQ(one("B" + le(1, 4) + "z"), PyValue(PyValue::Bytes{"z"}));      // BINBYTES
  EXPECT_EQ(one("\x8e" + le(0, 8)), PyValue(PyValue::Bytes{}));            // BINBYTES8
  EXPECT_STREQ(one("N").type_name(), "NoneType");
  EXPECT_STREQ(one("C\x00"s).type_name(), "bytes");
}

TEST(PythonPickle, ContainerAndMemoOpcodes) {
  auto one = [](const std::string& body) { return parse_pickle(proto(3) + body + ".", "c"); };
  // EMPTY_LIST, APPEND, MARK … APPENDS
  EXPECT_EQ(one("]K\x01" "a(K\x02K\x03" "e"), PyValue(PyValue::List{num(1), num(2), num(3)}));
  EXPECT_EQ(one("](e"), PyValue(PyValue::List{}));  // an empty APPENDS batch
  // EMPTY_TUPLE, TUPLE1, TUPLE2, TUPLE3, MARK … TUPLE
  EXPECT_EQ(one(")"), PyValue(PyValue::Tuple{}));
  EXPECT_EQ(one("N\x85"), PyValue(PyValue::Tuple{{PyValue()}}));
  EXPECT_EQ(one("K\x01K\x02\x86"), PyValue(PyValue::Tuple{{num(1), num(2)}}));
  EXPECT_EQ(one("K\x01K\x02K\x03\x87"), PyValue(PyValue::Tuple{{num(1), num(2), num(3)}}));
  EXPECT_EQ(one("(K\x01K\x02K\x03K\x04t"), PyValue(PyValue::Tuple{{num(1), num(2), num(3), num(4)}}));
  EXPECT_EQ(one("(t"), PyValue(PyValue::Tuple{}));
  // EMPTY_DICT, SETITEM, MARK … SETITEMS; keys may be tuples; insertion order is kept.
  EXPECT_EQ(one("}" + binunicode("b") + "K\x01s(" + binunicode("a") + "NK\x07K\x08\x86\x88u"),
            PyValue(PyValue::Dict{{str("b"), num(1)},
                                  {str("a"), PyValue()},
                                  {PyValue(PyValue::Tuple{{num(7), num(8)}}), PyValue(true)}}));
  // BINPUT/BINGET, LONG_BINPUT/LONG_BINGET, MEMOIZE (takes the next index: 2 here).
  EXPECT_EQ(one("](" + binunicode("w") + "q\x05" + "r\x00\x01\x00\x00"s + "\x94" + "h\x05" +
                "j\x00\x01\x00\x00"s + "h\x02" + "e"),
            PyValue(PyValue::List{str("w"), str("w"), str("w"), str("w")}));
  // FRAME only announces a length; its opcodes follow inline.
  EXPECT_EQ(parse_pickle(proto(4) + "\x95" + le(2, 8) + "N.", "f"), PyValue());
  // A pickle without PROTO (protocol 1 binary opcodes) is read too; bytes after STOP are ignored.
  EXPECT_EQ(parse_pickle("K\x05.trailing", "p1"), num(5));
}

// --- what is refused, and how it is reported ----------------------------------------

TEST(PythonPickle, RefusesObjectsNamingFileOpcodeAndOffset) {
  // pickle.dumps(collections.OrderedDict(), protocol=2): GLOBAL at byte 2.
  const std::string od =
      "\x80\x02\x63\x63\x6f\x6c\x6c\x65\x63\x74\x69\x6f\x6e\x73\x0a\x4f\x72\x64\x65\x72\x65\x64\x44\x69\x63\x74"
      "\x0a\x71\x00\x29\x52\x71\x01\x2e"s;
  std::string e = parse_error(od);
  EXPECT_NE(e.find("t.pkl"), std::string::npos) << e;
  EXPECT_NE(e.find("GLOBAL ('c', 0x63)"), std::string::npos) << e;
  EXPECT_NE(e.find("byte 2"), std::string::npos) << e;
  EXPECT_NE(e.find("not supported"), std::string::npos) << e;
  // pickle.dumps(set(), protocol=4); a REDUCE; an opcode that does not exist.
  e = parse_error("\x80\x04\x8f\x94\x2e"s);
  EXPECT_EQ(e.rfind("t.pkl: EMPTY_SET (0x8f): not supported", 0), 0u) << e;
  EXPECT_NE(e.find("(byte 2)"), std::string::npos) << e;
  EXPECT_NE(parse_error(proto(2) + "NNR.").find("REDUCE ('R', 0x52)"), std::string::npos);
  EXPECT_NE(parse_error(proto(2) + "\xff.").find("unknown opcode 0xff"), std::string::npos);
  // Protocol-0 text opcodes and Python 2 str are out of scope too.
  EXPECT_NE(parse_error("I5\n.").find("INT ('I', 0x49)"), std::string::npos);
  EXPECT_NE(parse_error(proto(2) + "U\x01x.").find("SHORT_BINSTRING"), std::string::npos);
  EXPECT_NE(parse_error(proto(6) + "N.").find("unsupported pickle protocol 6"), std::string::npos);
}

TEST(PythonPickle, RefusesMalformedAndTruncatedInput) {
  struct Case {
    std::string bytes, message;
  };
  const Case cases[] = {
      {"", "ends without STOP (byte 0)"},
      {proto(2) + "N", "ends without STOP (byte 3)"},
      {proto(2) + "X\x05\x00\x00\x00" "ab"s, "BINUNICODE ('X', 0x58): truncated: needs 5 more bytes, 2 left (byte 2)"},
      {proto(2) + "X\x05\x00"s, "truncated: needs 4 more bytes, 2 left"},
      {proto(2) + "\x8d" + le(uint64_t(1) << 62, 8), "truncated"},
      {proto(2) + "J\x01\x02", "BININT ('J', 0x4a): truncated"},
      {proto(2) + "G\x01", "truncated"},
      {proto(4) + "\x95" + le(100, 8) + "N.", "FRAME (0x95): truncated"},
      {proto(2) + "\x80", "PROTO (0x80): truncated"},
      {proto(2) + "a.", "stack underflow"},
      {proto(2) + "]e.", "no MARK"},
      {proto(2) + "N(a.", "stack underflow"},  // the stack below a MARK is out of reach
      {proto(2) + "NNa.", "the value below the items is not a list"},
      {proto(2) + "]NNs.", "not a dict"},
      {proto(2) + "}(Nu.", "odd number of items"},
      {proto(2) + "}]Ns.", "unhashable dict key"},
      {proto(2) + "}]\x85Ns.", "unhashable dict key"},  // a tuple holding a list
      {proto(2) + "N\x86.", "stack underflow"},
      {proto(2) + "h\x03.", "memo entry 3 was never stored"},
      {proto(2) + "q\x00."s, "stack underflow"},
      {proto(2) + "X\x02\x00\x00\x00\xc3\x28N."s, "not valid UTF-8"},
      {proto(2) + "X\x02\x00\x00\x00\xc0\x80N."s, "not valid UTF-8"},  // overlong NUL
      {proto(2) + "NN.", "2 values on the stack at STOP"},
      {proto(2) + ".", "0 values on the stack at STOP"},
      {proto(2) + "(N.", "MARK without a matching container"},
      {"\x80\x02\x5d\x71\x00\x68\x00\x61\x2e"s, "reference cycle"},  // l = []; l.append(l)
  };
  for (const auto& c : cases) {
    const std::string e = parse_error(c.bytes);
    EXPECT_NE(e.find(c.message), std::string::npos) << "got: " << e << "\nwanted: " << c.message;
    EXPECT_EQ(e.rfind("t.pkl: ", 0), 0u) << e;
  }
  // Nesting beyond 1000 containers and exponential sharing are refused, not overflowed.
  std::string deep = proto(2);
  for (int i = 0; i < 2000; ++i) deep += "]";
  for (int i = 0; i < 1999; ++i) deep += "a";
  EXPECT_NE(parse_error(deep + ".").find("nested deeper than 1000"), std::string::npos);
  // x = [x_prev, x_prev] 40 times, all collected in one list: 2^41 values from 400 bytes.
  std::string bomb = proto(2) + "](" + "]q\x00"s;
  for (int i = 0; i < 40; ++i) bomb += "](h\x00h\x00" "eq\x00"s;
  EXPECT_NE(parse_error(bomb + "e.").find("through shared references"), std::string::npos);
  // A missing file is a DataError naming it.
  EXPECT_NE(error_of([] { ms::eval::read_pickle("/nonexistent/x.pkl"); }).find("/nonexistent/x.pkl"),
            std::string::npos);
}

// --- POS classes and sentences --------------------------------------------------------

TEST(WordVectorizer, PosClassesFollowVipListsThenPos) {
  EXPECT_EQ(WV::kPosClasses, 15);
  EXPECT_EQ(WV::pos_class("left", "NOUN"), WV::kLocVip);
  EXPECT_EQ(WV::pos_class("left", "NOUN"), 9);
  EXPECT_EQ(WV::pos_class("counterclockwise", "ADV"), 9);
  EXPECT_EQ(WV::pos_class("thigh", "NOUN"), 10);    // Body_VIP
  EXPECT_EQ(WV::pos_class("feet", "NOUN"), 10);
  EXPECT_EQ(WV::pos_class("basketball", "NOUN"), 11);  // Obj_VIP
  EXPECT_EQ(WV::pos_class("walk", "VERB"), WV::kActVip);
  EXPECT_EQ(WV::pos_class("walk", "VERB"), 12);
  EXPECT_EQ(WV::pos_class("dance", "NOUN"), 12);  // the VIP list wins over any POS
  EXPECT_EQ(WV::pos_class("climb", "VERB"), 12);  // last of Act_list
  EXPECT_EQ(WV::pos_class("quickly", "ADV"), WV::kDescVip);
  EXPECT_EQ(WV::pos_class("quickly", "ADV"), 13);
  EXPECT_EQ(WV::pos_class("the", "DET"), WV::kDet);
  EXPECT_EQ(WV::pos_class("the", "DET"), 2);
  const char* pos[] = {"VERB", "NOUN", "DET", "ADP", "NUM", "AUX", "PRON", "ADJ", "ADV"};
  for (int c = 0; c < 9; ++c) EXPECT_EQ(WV::pos_class("person", pos[c]), c) << pos[c];
  EXPECT_EQ(WV::pos_class("xyz", "X"), WV::kOther);
  EXPECT_EQ(WV::pos_class("xyz", "X"), 14);
  EXPECT_EQ(WV::pos_class("and", "CCONJ"), 14);  // spaCy tags outside the enumerator
  EXPECT_EQ(WV::pos_class("person", "PROPN"), 14);
  EXPECT_EQ(WV::pos_class("person", "verb"), 14);  // case-sensitive, as a dict lookup
  EXPECT_EQ(WV::pos_class("person", "Obj_VIP"), 11);  // the original accepts VIP names as POS
  EXPECT_EQ(WV::pos_class("Left", "NOUN"), 1);  // VIP lists are lower case
}

TEST(WordVectorizer, LookupOfKnownAndUnknownWords) {
  const WordVectorizer v({"sos", "eos", "unk", "a", "left", "kick", "man"});
  EXPECT_EQ(v.size(), 7);
  EXPECT_EQ(v.unk_id(), 2);
  auto t = v.lookup("left/ADV");
  EXPECT_EQ(t.word_id, 4);
  EXPECT_EQ(t.pos_id, WV::kLocVip);
  t = v.lookup("man/NOUN");
  EXPECT_EQ(t.word_id, 6);
  EXPECT_EQ(t.pos_id, WV::kNoun);
  t = v.lookup("a/X");
  EXPECT_EQ(t.word_id, 3);
  EXPECT_EQ(t.pos_id, WV::kOther);
  // Unknown words: unk and OTHER, even with an enumerated POS or a VIP word.
  for (const char* token : {"xyz/X", "person/NOUN", "walk/VERB", "slowly/ADV", "/PUNCT", "Man/NOUN"}) {
    t = v.lookup(token);
    EXPECT_EQ(t.word_id, 2) << token;
    EXPECT_EQ(t.pos_id, WV::kOther) << token;
  }
  // Split at the last '/': the word "1/2" is unknown, not an error.
  t = v.lookup("1/2/NUM");
  EXPECT_EQ(t.word_id, 2);
  EXPECT_EQ(t.pos_id, WV::kOther);
  const std::string e = error_of([&] { v.lookup("man"); });
  EXPECT_NE(e.find("'man'"), std::string::npos) << e;
  EXPECT_NE(error_of([&] { v.lookup(""); }).find("''"), std::string::npos);
}

TEST(WordVectorizer, VocabularyNeedsUnkAndDistinctWords) {
  EXPECT_NE(error_of([] { WordVectorizer({"sos", "eos"}); }).find("'unk'"), std::string::npos);
  EXPECT_NE(error_of([] { WordVectorizer({"unk", "a", "a"}); }).find("'a' appears twice"), std::string::npos);
  // Only unk is required: a missing sos/eos becomes unk, as in the original.
  const WordVectorizer v({"x", "unk"});
  auto s = v.prepare({"x/NOUN"});
  EXPECT_EQ(s.word_ids[0], 1);
  EXPECT_EQ(s.word_ids[1], 0);
  EXPECT_EQ(s.word_ids[2], 1);
}

std::vector<std::string> real_words() {
  const PyValue v = ms::eval::read_pickle(glove_dir() / "our_vab_words.pkl");
  std::vector<std::string> words;
  for (const auto& w : *v.get_if<PyValue::List>()) words.push_back(*w.get_if<std::string>());
  return words;
}

TEST(WordVectorizer, PreparesCaptionWithRealVocabulary) {
  MS_SAMPLE_DATA_OR_SKIP(kGloveWords);
  const WordVectorizer v(real_words());
  ASSERT_EQ(v.size(), 4199);
  // Indices from our_vab_words.pkl: sos 0, eos 1, unk 2, a 3, man 4, kick 5, something 6,
  // with 9, his 10, left 11, leg 12, the 39; "feet" is a Body_VIP word missing from it.
  const auto s = v.prepare({"a/DET", "man/NOUN", "kick/VERB", "something/PRON", "with/ADP", "his/DET",
                            "left/ADJ", "leg/NOUN", "feet/NOUN"});
  EXPECT_EQ(s.length, 11);
  std::vector<int64_t> ids = {0, 3, 4, 5, 6, 9, 10, 11, 12, 2, 1};
  std::vector<int64_t> pos = {14, 2, 1, 12, 6, 3, 2, 9, 10, 14, 14};
  ids.resize(22, 2);
  pos.resize(22, 14);
  EXPECT_EQ(s.word_ids, ids);
  EXPECT_EQ(s.pos_ids, pos);
}

TEST(WordVectorizer, CropsAtMaxTextLenAndPadsTo22) {
  const WordVectorizer v({"sos", "eos", "unk", "a", "b"});
  auto tokens = [](int n) {
    std::vector<std::string> t;
    for (int i = 0; i < n; ++i) t.push_back(i % 2 ? "b/NOUN" : "a/DET");
    return t;
  };
  for (int n : {0, 1, 19, 20, 21, 25}) {
    const auto s = v.prepare(tokens(n));
    const int kept = std::min(n, 20);
    EXPECT_EQ(s.length, kept + 2) << n;
    ASSERT_EQ(s.word_ids.size(), 22u) << n;
    ASSERT_EQ(s.pos_ids.size(), 22u) << n;
    EXPECT_EQ(s.word_ids[0], 0);
    EXPECT_EQ(s.pos_ids[0], WV::kOther);
    for (int i = 0; i < kept; ++i) {
      EXPECT_EQ(s.word_ids[1 + i], i % 2 ? 4 : 3) << n << " " << i;
      EXPECT_EQ(s.pos_ids[1 + i], i % 2 ? WV::kNoun : WV::kDet) << n << " " << i;
    }
    EXPECT_EQ(s.word_ids[kept + 1], 1) << n;  // eos right after the last kept token
    for (int i = kept + 2; i < 22; ++i) {
      EXPECT_EQ(s.word_ids[i], 2) << n << " " << i;
      EXPECT_EQ(s.pos_ids[i], WV::kOther);
    }
  }
  // Another max_text_len; tokens past the crop are never looked up (no error for them).
  std::vector<std::string> t = {"a/DET", "b/NOUN", "a/DET", "malformed"};
  const auto s = v.prepare(t, 3);
  EXPECT_EQ(s.length, 5);
  EXPECT_EQ(s.word_ids, (std::vector<int64_t>{0, 3, 4, 3, 1}));
  EXPECT_NE(error_of([&] { v.prepare(t, 20); }).find("'malformed'"), std::string::npos);
}

TEST(WordVectorizer, GloveFreeVocabularyByCountThenAlphabet) {
  const std::vector<std::vector<std::string>> captions = {
      {"a/DET", "man/NOUN", "walk/VERB", "forward/ADV"},
      {"a/DET", "person/NOUN", "walk/VERB", "unk/X"},
      {"the/DET", "man/NOUN", "a/DET", "sos/X"}};
  // a 3; man 2, walk 2; forward, person, the 1 each; sos and unk not repeated.
  EXPECT_EQ(ms::eval::glove_free_vocabulary(captions),
            (std::vector<std::string>{"sos", "eos", "unk", "a", "man", "walk", "forward", "person", "the"}));
  EXPECT_EQ(ms::eval::glove_free_vocabulary({}), (std::vector<std::string>{"sos", "eos", "unk"}));
  EXPECT_NE(error_of([] { ms::eval::glove_free_vocabulary({{"a/DET", "oops"}}); }).find("'oops'"),
            std::string::npos);
  // It makes a valid vectorizer vocabulary.
  const WordVectorizer v(ms::eval::glove_free_vocabulary(captions));
  EXPECT_EQ(v.lookup("walk/VERB").word_id, 5);
}

// --- load_glove ----------------------------------------------------------------------

std::string words_pickle(const std::vector<std::string>& words) {
  std::string b = proto(2) + "](";
  for (const auto& w : words) b += binunicode(w);
  return b + "e.";
}
std::string idx_pickle(const std::vector<std::pair<std::string, int32_t>>& entries) {
  std::string b = proto(2) + "}(";
  for (const auto& [w, i] : entries) b += binunicode(w) + binint(i);
  return b + "u.";
}
void write_bytes(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream(p, std::ios::binary) << bytes;
}

TEST(LoadGlove, RealPicklesWithGeneratedVectors) {
  MS_SAMPLE_DATA_OR_SKIP(kGloveWords, kGloveIndex);
  ms::test::ScratchDir dir("glove");
  for (const char* f : {"our_vab_words.pkl", "our_vab_idx.pkl"})
    std::filesystem::copy_file(glove_dir() / f, dir / f);
  std::mt19937 rng(7);
  std::normal_distribution<float> normal;
  std::vector<float> data(4199 * 300);
  for (auto& x : data) x = normal(rng);
  ms::write_npy(dir / "our_vab_data.npy", {4199, 300}, data.data());

  const auto wv = ms::eval::load_glove(dir.path());
  ASSERT_EQ(wv.words.size(), 4199u);
  EXPECT_EQ(wv.words[5], "kick");
  EXPECT_EQ(wv.index.at("kick"), 5);
  for (size_t i = 0; i < wv.words.size(); ++i) ASSERT_EQ(wv.index.at(wv.words[i]), int64_t(i));
  ASSERT_EQ(wv.vectors.rows(), 4199);
  ASSERT_EQ(wv.vectors.cols(), 300);
  for (int r : {0, 5, 4198})  // row r is words[r]'s vector (row-major file)
    for (int c : {0, 1, 299}) EXPECT_EQ(wv.vectors(r, c), data[r * 300 + c]) << r << "," << c;
}

TEST(LoadGlove, SmallHandMadeSetAndDisagreements) {
  ms::test::ScratchDir dir("glove");
  const std::vector<std::string> words = {"sos", "eos", "unk", "walk"};
  const std::vector<float> data = {0, 1, 2, 3, 4, 5, 6, 7};
  auto write_set = [&](const std::string& prefix, const std::string& w, const std::string& idx,
                       std::vector<int64_t> shape) {
    write_bytes(dir / (prefix + "_words.pkl"), w);
    write_bytes(dir / (prefix + "_idx.pkl"), idx);
    ms::write_npy(dir / (prefix + "_data.npy"), shape, data.data());
  };
  const std::string good_idx = idx_pickle({{"sos", 0}, {"eos", 1}, {"unk", 2}, {"walk", 3}});
  write_set("ok", words_pickle(words), good_idx, {4, 2});
  const auto wv = ms::eval::load_glove(dir.path(), "ok");
  EXPECT_EQ(wv.words, words);
  EXPECT_EQ(wv.vectors(3, 0), 6.f);
  EXPECT_EQ(wv.vectors(3, 1), 7.f);
  EXPECT_EQ(wv.vectors(1, 0), 2.f);

  auto load_error = [&](const std::string& prefix) {
    return error_of([&] { ms::eval::load_glove(dir.path(), prefix); });
  };
  auto expect_error = [&](const std::string& prefix, const std::string& file, const std::string& what) {
    const std::string e = load_error(prefix);
    EXPECT_NE(e.find(file), std::string::npos) << e;
    EXPECT_NE(e.find(what), std::string::npos) << e;
  };
  write_set("rows", words_pickle(words), good_idx, {2, 4});
  expect_error("rows", "rows_data.npy", "shape (2, 4)");
  write_set("swap", words_pickle(words), idx_pickle({{"sos", 0}, {"eos", 1}, {"unk", 3}, {"walk", 2}}), {4, 2});
  expect_error("swap", "swap_idx.pkl", "'unk' has index 3 but is word 2");
  write_set("few", words_pickle(words), idx_pickle({{"sos", 0}, {"eos", 1}, {"unk", 2}}), {4, 2});
  expect_error("few", "few_idx.pkl", "3 entries");
  write_set("other", words_pickle(words), idx_pickle({{"sos", 0}, {"eos", 1}, {"unk", 2}, {"run", 3}}), {4, 2});
  expect_error("other", "other_idx.pkl", "'run' is not in");
  write_set("dup", words_pickle({"sos", "eos", "sos", "walk"}), good_idx, {4, 2});
  expect_error("dup", "dup_words.pkl", "'sos' appears twice");
  write_set("type", proto(2) + "](" + binunicode("sos") + "K\x01" "e.", good_idx, {4, 2});
  expect_error("type", "type_words.pkl", "word 1 has type int, not str");
  write_set("dict", good_idx, good_idx, {4, 2});
  expect_error("dict", "dict_words.pkl", "got dict");
  write_set("val", words_pickle(words),
            proto(2) + "}(" + binunicode("sos") + "N" + binunicode("eos") + binint(1) + binunicode("unk") +
                binint(2) + binunicode("walk") + binint(3) + "u.",
            {4, 2});
  expect_error("val", "val_idx.pkl", "str -> NoneType");
  write_set("bad", words_pickle(words), "\x80\x02\x63os\nsystem\n.", {4, 2});
  expect_error("bad", "bad_idx.pkl", "GLOBAL");
  expect_error("missing", "missing_words.pkl", "");
}

}  // namespace
