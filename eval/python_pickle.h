// A reader for Python pickles of plain data, enough for the T2M evaluator's GloVe
// vocabulary (`our_vab_words.pkl`, a list of str; `our_vab_idx.pkl`, a dict str → int)
// without Python. Protocols 2–5 (and the binary opcodes of protocol 1): None, bool,
// int (64-bit), float, str, bytes, list, tuple and dict, with the memo, frames and
// marks. Anything that would run code or build an object (GLOBAL, REDUCE, BUILD,
// numpy arrays, …) is a DataError naming the file, the opcode and its byte offset:
// the reader never constructs anything but the values below.
//
// PickleKind::kTorchSave also reads the `data.pkl` of a torch.save archive (what every
// checkpoint of the field is): `collections.OrderedDict` (state dicts; their `_metadata`
// BUILD is dropped), tensors rebuilt by `torch._utils._rebuild_tensor_v2` (or
// `_rebuild_parameter`) from persistent storage ids (any `torch.*Storage` class), as TensorRef values that name the
// archive record holding the data, and the type tags LibTorch's own writer adds
// (`torch.jit._pickle.restore_type_tag`, kept as the value). No other global is accepted.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <type_traits>
#include <utility>
#include <variant>
#include <vector>

namespace ms::eval {

// One Python value with value semantics: shared references in the pickle (the memo)
// become copies, which is the same thing for plain data.
class PyValue {
 public:
  struct None {
    bool operator==(const None&) const { return true; }
  };
  struct Bytes {
    std::string data;
    bool operator==(const Bytes& o) const { return data == o.data; }
  };
  using List = std::vector<PyValue>;
  // A struct so that a tuple and a list are different alternatives.
  struct Tuple {
    std::vector<PyValue> items;
    bool operator==(const Tuple& o) const { return items == o.items; }
  };
  // A tensor of a torch.save archive: `storage_key` names the record `data/<key>` that
  // holds its storage; the tensor is as_strided(sizes, strides, storage_offset) of it.
  struct TensorRef {
    std::string storage_type;  // the storage class torch.save names: "FloatStorage", "LongStorage", ...
    std::string storage_key;
    int64_t storage_offset = 0;
    std::vector<int64_t> sizes, strides;
    bool operator==(const TensorRef& o) const {
      return storage_type == o.storage_type && storage_key == o.storage_key && storage_offset == o.storage_offset &&
             sizes == o.sizes && strides == o.strides;
    }
  };
  // Entries in insertion order, as a Python 3.7+ dict iterates. A key the pickle sets
  // twice (Python's pickler never writes one) appears twice; Python would keep the last.
  using Dict = std::vector<std::pair<PyValue, PyValue>>;
  // str is UTF-8 (validated).
  using Storage = std::variant<None, bool, int64_t, double, std::string, Bytes, List, Tuple, Dict, TensorRef>;

  PyValue() = default;
  // Any alternative of Storage; pass the exact type (int64_t, not int).
  template <typename T, typename = std::enable_if_t<!std::is_same_v<std::decay_t<T>, PyValue>>>
  explicit PyValue(T value) : value_(std::move(value)) {}

  template <typename T>
  bool is() const { return std::holds_alternative<T>(value_); }
  // nullptr when the value has another type.
  template <typename T>
  const T* get_if() const { return std::get_if<T>(&value_); }
  const Storage& storage() const { return value_; }

  // Python's name for the type: "NoneType", "bool", "int", "float", "str", "bytes",
  // "list", "tuple", "dict", "Tensor" (for error messages).
  const char* type_name() const;

  bool operator==(const PyValue& o) const { return value_ == o.value_; }
  bool operator!=(const PyValue& o) const { return !(value_ == o.value_); }

 private:
  Storage value_;
};

enum class PickleKind { kPlainData, kTorchSave };

// Parses one pickle from `bytes`; `name` (usually the file) starts every error message.
// Bytes after STOP are ignored, as pickle.loads does.
PyValue parse_pickle(const std::string& bytes, const std::string& name, PickleKind kind = PickleKind::kPlainData);

// parse_pickle of a whole file; DataError naming it when it cannot be read.
PyValue read_pickle(const std::filesystem::path& path);

}  // namespace ms::eval
