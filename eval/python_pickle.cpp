#include "eval/python_pickle.h"

#include <cstring>
#include <deque>
#include <unordered_map>

#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::eval {

const char* PyValue::type_name() const {
  static const char* const names[] = {"NoneType", "bool", "int",   "float", "str",
                                      "bytes",    "list", "tuple", "dict",  "Tensor"};
  static_assert(std::variant_size_v<Storage> == sizeof names / sizeof names[0]);
  return names[value_.index()];
}

namespace {

// Every opcode of pickle protocols 0–5, for the error message of the ones not read.
const char* opcode_name(unsigned char op) {
  switch (op) {
    case '(': return "MARK";            case '.': return "STOP";
    case '0': return "POP";             case '1': return "POP_MARK";
    case '2': return "DUP";             case 'F': return "FLOAT";
    case 'I': return "INT";             case 'J': return "BININT";
    case 'K': return "BININT1";         case 'L': return "LONG";
    case 'M': return "BININT2";         case 'N': return "NONE";
    case 'P': return "PERSID";          case 'Q': return "BINPERSID";
    case 'R': return "REDUCE";          case 'S': return "STRING";
    case 'T': return "BINSTRING";       case 'U': return "SHORT_BINSTRING";
    case 'V': return "UNICODE";         case 'X': return "BINUNICODE";
    case 'a': return "APPEND";          case 'b': return "BUILD";
    case 'c': return "GLOBAL";          case 'd': return "DICT";
    case '}': return "EMPTY_DICT";      case 'e': return "APPENDS";
    case 'g': return "GET";             case 'h': return "BINGET";
    case 'i': return "INST";            case 'j': return "LONG_BINGET";
    case 'l': return "LIST";            case ']': return "EMPTY_LIST";
    case 'o': return "OBJ";             case 'p': return "PUT";
    case 'q': return "BINPUT";          case 'r': return "LONG_BINPUT";
    case 's': return "SETITEM";         case 't': return "TUPLE";
    case ')': return "EMPTY_TUPLE";     case 'u': return "SETITEMS";
    case 'G': return "BINFLOAT";        case 'B': return "BINBYTES";
    case 'C': return "SHORT_BINBYTES";  case 0x80: return "PROTO";
    case 0x81: return "NEWOBJ";         case 0x82: return "EXT1";
    case 0x83: return "EXT2";           case 0x84: return "EXT4";
    case 0x85: return "TUPLE1";         case 0x86: return "TUPLE2";
    case 0x87: return "TUPLE3";         case 0x88: return "NEWTRUE";
    case 0x89: return "NEWFALSE";       case 0x8a: return "LONG1";
    case 0x8b: return "LONG4";          case 0x8c: return "SHORT_BINUNICODE";
    case 0x8d: return "BINUNICODE8";    case 0x8e: return "BINBYTES8";
    case 0x8f: return "EMPTY_SET";      case 0x90: return "ADDITEMS";
    case 0x91: return "FROZENSET";      case 0x92: return "NEWOBJ_EX";
    case 0x93: return "STACK_GLOBAL";   case 0x94: return "MEMOIZE";
    case 0x95: return "FRAME";          case 0x96: return "BYTEARRAY8";
    case 0x97: return "NEXT_BUFFER";    case 0x98: return "READONLY_BUFFER";
    default: return nullptr;
  }
}

std::string describe_opcode(unsigned char op) {
  static const char hex[] = "0123456789abcdef";
  std::string code = std::string("0x") + hex[op >> 4] + hex[op & 15];
  const char* name = opcode_name(op);
  if (!name) return "unknown opcode " + code;
  std::string s = std::string(name) + " (";
  if (op >= 0x20 && op < 0x7f) s += std::string("'") + char(op) + "', ";
  return s + code + ")";
}

// Python decodes pickled str with 'utf-8', 'surrogatepass': UTF-8 whose code points
// may include lone surrogates (U+D800–DFFF).
bool valid_utf8(const std::string& s) {
  size_t i = 0, n = s.size();
  while (i < n) {
    unsigned char c = s[i];
    int len = c < 0x80 ? 1 : (c >> 5) == 6 ? 2 : (c >> 4) == 14 ? 3 : (c >> 3) == 30 ? 4 : 0;
    if (len == 0 || i + len > n) return false;
    uint32_t cp = len == 1 ? c : c & (0x7f >> len);
    for (int k = 1; k < len; ++k) {
      unsigned char cc = s[i + k];
      if ((cc >> 6) != 2) return false;
      cp = (cp << 6) | (cc & 0x3f);
    }
    static const uint32_t min_cp[] = {0, 0, 0x80, 0x800, 0x10000};
    if (cp < min_cp[len] || cp > 0x10ffff) return false;  // overlong or out of range
    i += len;
  }
  return true;
}

// While parsing, containers are mutable nodes so that the memo refers to the object
// itself (a list is memoized empty, then filled by APPENDS), as in Python. The nodes
// live in an arena; the result is converted to PyValue at STOP.
struct Node {
  // kGlobal and kStorage only exist while parsing a torch.save pickle: a class or
  // function named by GLOBAL (`text` = "module.name") and a persistent storage id.
  enum Kind { kScalar, kList, kTuple, kDict, kGlobal, kStorage } kind = kScalar;
  PyValue scalar;
  std::string text;  // kGlobal: module.name; kStorage: the record key
  std::string storage_type;  // kStorage
  std::vector<Node*> items;  // dict: key, value, key, value, …
  bool converting = false;   // on the current conversion path: a reference cycle
};

// Nesting and expansion limits of the conversion: a nested or self-sharing pickle
// must not exhaust the C++ stack or memory (each BINGET of a list copies it). Without
// shared containers a pickle holds at most one value per byte, so the budget only
// bites on pickles that multiply containers through the memo.
constexpr int kMaxDepth = 1000;
int64_t value_budget(size_t bytes) { return 4 * static_cast<int64_t>(bytes) + (int64_t(1) << 20); }

class Parser {
 public:
  Parser(const std::string& bytes, const std::string& name, PickleKind kind)
      : in_(bytes), name_(name), kind_(kind) {}

  PyValue run() {
    while (true) {
      if (pos_ >= in_.size()) fail_at(pos_, "pickle data ends without STOP");
      op_pos_ = pos_;
      op_ = static_cast<unsigned char>(in_[pos_++]);
      if (op_ == '.') break;
      step();
    }
    if (!marks_.empty()) fail("MARK without a matching container opcode before STOP");
    if (stack_.size() != 1)
      fail(std::to_string(stack_.size()) + " values on the stack at STOP, expected 1");
    int64_t budget = value_budget(in_.size());
    return convert(stack_.back(), 0, budget);
  }

 private:
  [[noreturn]] void fail_at(size_t offset, const std::string& what) const {
    throw DataError(name_ + ": " + what + " (byte " + std::to_string(offset) + ")");
  }
  [[noreturn]] void fail(const std::string& what) const {
    fail_at(op_pos_, describe_opcode(op_) + ": " + what);
  }

  // The next n argument bytes of the current opcode.
  const char* take(uint64_t n) {
    if (n > in_.size() - pos_)
      fail("truncated: needs " + std::to_string(n) + " more bytes, " + std::to_string(in_.size() - pos_) +
           " left");
    const char* p = in_.data() + pos_;
    pos_ += static_cast<size_t>(n);
    return p;
  }
  uint64_t take_le(int n) {  // unsigned little-endian integer of n bytes
    const char* p = take(n);
    uint64_t v = 0;
    for (int k = n - 1; k >= 0; --k) v = (v << 8) | static_cast<unsigned char>(p[k]);
    return v;
  }

  Node* make(Node::Kind kind, PyValue scalar = PyValue()) {
    arena_.push_back(Node{kind, std::move(scalar), {}, {}, {}, false});
    return &arena_.back();
  }

  // ------------------------------------------------------------- torch.save pickles
  // "torch.FloatStorage" -> "FloatStorage"; empty for a global that is not a storage class.
  static std::string storage_class(const std::string& global) {
    const std::string prefix = "torch.", suffix = "Storage";
    if (global.size() <= prefix.size() + suffix.size() || global.compare(0, prefix.size(), prefix) != 0 ||
        global.compare(global.size() - suffix.size(), suffix.size(), suffix) != 0 ||
        global.find('.', prefix.size()) != std::string::npos)
      return {};
    return global.substr(prefix.size());
  }
  void require_torch() {
    if (kind_ != PickleKind::kTorchSave)
      fail("not supported: only None, bool, int, float, str, bytes, list, tuple and dict can be read");
  }
  void push_global(const std::string& module, const std::string& name) {
    require_torch();
    const std::string global = module + "." + name;
    if (global != "collections.OrderedDict" && global != "torch._utils._rebuild_tensor_v2" &&
        global != "torch._utils._rebuild_parameter" && global != "torch.jit._pickle.restore_type_tag" &&
        storage_class(global).empty())
      fail("'" + global + "' is not a state-dict value (only OrderedDict, tensors and their storages are read)");
    Node* n = make(Node::kGlobal);
    n->text = global;
    push(n);
  }
  std::string take_line() {
    const size_t end = in_.find('\n', pos_);
    if (end == std::string::npos) fail("truncated: a GLOBAL line has no end");
    std::string line = in_.substr(pos_, end - pos_);
    pos_ = end + 1;
    return line;
  }
  const std::string& text_of(const Node* n, const char* what) {
    if (n->kind != Node::kScalar || !n->scalar.is<std::string>()) fail(std::string(what) + " is not a str");
    return *n->scalar.get_if<std::string>();
  }
  int64_t int_of(const Node* n, const char* what) {
    if (n->kind != Node::kScalar || !n->scalar.is<int64_t>()) fail(std::string(what) + " is not an int");
    return *n->scalar.get_if<int64_t>();
  }
  std::vector<int64_t> ints_of(const Node* n, const char* what) {
    if (n->kind != Node::kTuple) fail(std::string(what) + " is not a tuple");
    std::vector<int64_t> out;
    for (const Node* item : n->items) out.push_back(int_of(item, what));
    return out;
  }
  // BINPERSID: ('storage', storage class, key, location, numel) -> a storage node.
  void persistent_id() {
    require_torch();
    const Node* pid = pop();
    if (pid->kind != Node::kTuple || pid->items.size() < 5 || text_of(pid->items[0], "the persistent id's tag") != "storage")
      fail("a persistent id that is not ('storage', type, key, location, size)");
    const Node* type = pid->items[1];
    const std::string storage_type = type->kind == Node::kGlobal ? storage_class(type->text) : std::string();
    if (storage_type.empty()) fail("a persistent id without a storage type");
    Node* storage = make(Node::kStorage);
    storage->text = text_of(pid->items[2], "the storage key");
    storage->storage_type = storage_type;
    push(storage);
  }
  void reduce() {
    require_torch();
    const Node* args = pop();
    const Node* callable = pop();
    if (callable->kind != Node::kGlobal || args->kind != Node::kTuple) fail("REDUCE of something that is not a global");
    const std::vector<Node*>& a = args->items;
    if (callable->text == "collections.OrderedDict") {
      if (!a.empty()) fail("OrderedDict with arguments");
      push(make(Node::kDict));
    } else if (callable->text == "torch._utils._rebuild_tensor_v2") {
      if (a.size() < 4 || a[0]->kind != Node::kStorage) fail("a tensor without (storage, offset, size, stride)");
      PyValue::TensorRef t;
      t.storage_type = a[0]->storage_type;
      t.storage_key = a[0]->text;
      t.storage_offset = int_of(a[1], "the storage offset");
      t.sizes = ints_of(a[2], "the size");
      t.strides = ints_of(a[3], "the stride");
      if (t.sizes.size() != t.strides.size()) fail("size and stride of different lengths");
      push_scalar(PyValue(std::move(t)));
    } else if (callable->text == "torch.jit._pickle.restore_type_tag") {  // LibTorch's writer: (value, type)
      if (a.size() != 2) fail("restore_type_tag without (value, type)");
      push(a[0]);
    } else if (callable->text == "torch._utils._rebuild_parameter") {
      if (a.empty() || a[0]->kind != Node::kScalar || !a[0]->scalar.is<PyValue::TensorRef>())
        fail("a parameter without its tensor");
      push(a[0]);
    } else {
      fail("'" + callable->text + "' cannot be called");
    }
  }
  // BUILD sets an object's state: for an OrderedDict that is the state dict's
  // `_metadata` (module versions), which loading by name does not need.
  void build() {
    require_torch();
    pop();
    if (top()->kind != Node::kDict) fail("BUILD of something that is not an OrderedDict");
  }
  void push(Node* n) { stack_.push_back(n); }
  void push_scalar(PyValue v) { push(make(Node::kScalar, std::move(v))); }

  // Values above the innermost MARK (Python 3 hides the stack below a mark).
  size_t available() const { return stack_.size() - (marks_.empty() ? 0 : marks_.back()); }
  Node* top() {
    if (available() == 0) fail("stack underflow");
    return stack_.back();
  }
  Node* pop() {
    Node* n = top();
    stack_.pop_back();
    return n;
  }
  std::vector<Node*> pop_to_mark() {
    if (marks_.empty()) fail("no MARK on the stack");
    std::vector<Node*> items(stack_.begin() + marks_.back(), stack_.end());
    stack_.resize(marks_.back());
    marks_.pop_back();
    return items;
  }
  Node* container(Node::Kind kind, const char* what) {
    Node* n = top();
    if (n->kind != kind) fail(std::string("the value below the items is not a ") + what);
    return n;
  }
  void check_hashable(const Node* key) {
    if (key->kind == Node::kList || key->kind == Node::kDict) fail("unhashable dict key");
    if (key->kind == Node::kTuple)
      for (const Node* k : key->items) check_hashable(k);
  }
  void add_items(Node* dict, const std::vector<Node*>& kv) {
    for (size_t k = 0; k < kv.size(); k += 2) check_hashable(kv[k]);
    dict->items.insert(dict->items.end(), kv.begin(), kv.end());
  }
  void memo_put(uint64_t index) { memo_[index] = top(); }
  void memo_get(uint64_t index) {
    auto it = memo_.find(index);
    if (it == memo_.end()) fail("memo entry " + std::to_string(index) + " was never stored");
    push(it->second);
  }
  std::string take_str(uint64_t n) {
    std::string s(take(n), static_cast<size_t>(n));
    if (!valid_utf8(s)) fail("str is not valid UTF-8");
    return s;
  }
  // LONG1: two's-complement little-endian of n bytes; must fit in int64.
  int64_t take_long(uint64_t n) {
    const char* p = take(n);
    if (n == 0) return 0;
    bool negative = static_cast<unsigned char>(p[n - 1]) & 0x80;
    for (uint64_t k = 8; k < n; ++k)  // bytes past the 8th may only repeat the sign
      if (static_cast<unsigned char>(p[k]) != (negative ? 0xff : 0x00)) fail("int does not fit in 64 bits");
    uint64_t v = negative ? ~uint64_t(0) : 0;
    for (int64_t k = std::min<int64_t>(n, 8) - 1; k >= 0; --k) v = (v << 8) | static_cast<unsigned char>(p[k]);
    if (n > 8 && bool(v >> 63) != negative) fail("int does not fit in 64 bits");
    return static_cast<int64_t>(v);
  }

  void step() {
    switch (op_) {
      case 0x80: {  // PROTO
        int version = static_cast<unsigned char>(*take(1));
        if (version > 5) fail("unsupported pickle protocol " + std::to_string(version));
        return;
      }
      case 0x95:  // FRAME: a length prefix for buffering; the opcodes follow inline
        if (take_le(8) > in_.size() - pos_) fail("truncated: the frame is longer than the data");
        return;
      case '(': marks_.push_back(stack_.size()); return;
      case 'N': push_scalar(PyValue()); return;
      case 0x88: push_scalar(PyValue(true)); return;
      case 0x89: push_scalar(PyValue(false)); return;
      case 'J': push_scalar(PyValue(int64_t(int32_t(uint32_t(take_le(4)))))); return;
      case 'K': push_scalar(PyValue(int64_t(take_le(1)))); return;
      case 'M': push_scalar(PyValue(int64_t(take_le(2)))); return;
      case 0x8a: push_scalar(PyValue(take_long(take_le(1)))); return;
      case 'G': {  // big-endian IEEE double
        const char* p = take(8);
        uint64_t bits = 0;
        for (int k = 0; k < 8; ++k) bits = (bits << 8) | static_cast<unsigned char>(p[k]);
        double d;
        std::memcpy(&d, &bits, 8);
        push_scalar(PyValue(d));
        return;
      }
      case 0x8c: push_scalar(PyValue(take_str(take_le(1)))); return;
      case 'X': push_scalar(PyValue(take_str(take_le(4)))); return;
      case 0x8d: push_scalar(PyValue(take_str(take_le(8)))); return;
      case 'C': { uint64_t n = take_le(1); push_scalar(PyValue(PyValue::Bytes{std::string(take(n), n)})); return; }
      case 'B': { uint64_t n = take_le(4); push_scalar(PyValue(PyValue::Bytes{std::string(take(n), n)})); return; }
      case 0x8e: { uint64_t n = take_le(8); push_scalar(PyValue(PyValue::Bytes{std::string(take(n), n)})); return; }
      case ']': push(make(Node::kList)); return;
      case ')': push(make(Node::kTuple)); return;
      case '}': push(make(Node::kDict)); return;
      case 'a': { Node* v = pop(); container(Node::kList, "list")->items.push_back(v); return; }
      case 'e': {
        auto items = pop_to_mark();
        Node* list = container(Node::kList, "list");
        list->items.insert(list->items.end(), items.begin(), items.end());
        return;
      }
      case 't': { Node* t = make(Node::kTuple); t->items = pop_to_mark(); push(t); return; }
      case 0x85: case 0x86: case 0x87: {  // TUPLE1..3
        size_t n = op_ - 0x84;
        if (available() < n) fail("stack underflow");
        Node* t = make(Node::kTuple);
        t->items.assign(stack_.end() - n, stack_.end());
        stack_.resize(stack_.size() - n);
        push(t);
        return;
      }
      case 's': {
        Node* value = pop();
        Node* key = pop();
        add_items(container(Node::kDict, "dict"), {key, value});
        return;
      }
      case 'u': {
        auto kv = pop_to_mark();
        if (kv.size() % 2) fail("odd number of items (keys and values)");
        add_items(container(Node::kDict, "dict"), kv);
        return;
      }
      case 'q': memo_put(take_le(1)); return;
      case 'r': memo_put(take_le(4)); return;
      case 0x94: memo_put(memo_.size()); return;  // MEMOIZE: the next free index
      case 'h': memo_get(take_le(1)); return;
      case 'j': memo_get(take_le(4)); return;
      case 'c': {  // GLOBAL "module\nname\n"
        require_torch();
        std::string module = take_line();
        push_global(module, take_line());
        return;
      }
      case 0x93: {  // STACK_GLOBAL
        require_torch();
        const Node* name = pop();
        const Node* module = pop();
        push_global(text_of(module, "the module name"), text_of(name, "the global's name"));
        return;
      }
      case 'Q': persistent_id(); return;
      case 'R': reduce(); return;
      case 'b': build(); return;
      default:
        fail("not supported: only None, bool, int, float, str, bytes, list, tuple and dict can be read");
    }
  }

  PyValue convert(Node* n, int depth, int64_t& budget) {
    if (--budget < 0)
      fail_at(op_pos_, "pickle expands to more than " + std::to_string(value_budget(in_.size())) +
                           " values through shared references");
    if (n->kind == Node::kScalar) return n->scalar;
    if (n->kind == Node::kGlobal || n->kind == Node::kStorage)
      fail_at(op_pos_, "a " + std::string(n->kind == Node::kGlobal ? "global" : "storage") +
                           " outside a tensor is not a state-dict value");
    if (depth >= kMaxDepth) fail_at(op_pos_, "containers nested deeper than " + std::to_string(kMaxDepth));
    if (n->converting) fail_at(op_pos_, "a container contains itself (reference cycle)");
    n->converting = true;
    std::vector<PyValue> items;
    items.reserve(n->items.size());
    for (Node* c : n->items) items.push_back(convert(c, depth + 1, budget));
    n->converting = false;
    if (n->kind == Node::kList) return PyValue(std::move(items));
    if (n->kind == Node::kTuple) return PyValue(PyValue::Tuple{std::move(items)});
    PyValue::Dict dict;
    dict.reserve(items.size() / 2);
    for (size_t k = 0; k < items.size(); k += 2) dict.emplace_back(std::move(items[k]), std::move(items[k + 1]));
    return PyValue(std::move(dict));
  }

  const std::string& in_;
  const std::string& name_;
  PickleKind kind_;
  size_t pos_ = 0, op_pos_ = 0;
  unsigned char op_ = 0;
  std::deque<Node> arena_;  // stable addresses
  std::vector<Node*> stack_;
  std::vector<size_t> marks_;  // stack sizes at each MARK
  std::unordered_map<uint64_t, Node*> memo_;
};

}  // namespace

PyValue parse_pickle(const std::string& bytes, const std::string& name, PickleKind kind) {
  return Parser(bytes, name, kind).run();
}

PyValue read_pickle(const std::filesystem::path& path) { return parse_pickle(read_file(path), path.string()); }

}  // namespace ms::eval
