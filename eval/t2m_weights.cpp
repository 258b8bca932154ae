#include "eval/t2m_weights.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <caffe2/serialize/inline_container.h>

#include <memory>
#include <set>

#include "eval/python_pickle.h"
#include "src/util/error.h"

namespace ms::eval {

namespace {

// The element type of a torch.save storage class.
c10::ScalarType scalar_type(const std::string& storage_type, const std::string& source, const std::string& name) {
  static const std::pair<const char*, c10::ScalarType> types[] = {
      {"FloatStorage", c10::kFloat}, {"DoubleStorage", c10::kDouble}, {"HalfStorage", c10::kHalf},
      {"BFloat16Storage", c10::kBFloat16}, {"LongStorage", c10::kLong}, {"IntStorage", c10::kInt},
      {"ShortStorage", c10::kShort}, {"CharStorage", c10::kChar}, {"ByteStorage", c10::kByte},
      {"BoolStorage", c10::kBool}};
  for (const auto& [type_name, type] : types)
    if (storage_type == type_name) return type;
  throw DataError(source + ": tensor '" + name + "' is stored as " + storage_type + ", not a real or integer type");
}

// The tensor a TensorRef names, copied out of the archive's `data/<key>` record.
torch::Tensor materialize(caffe2::serialize::PyTorchStreamReader& archive, const PyValue::TensorRef& ref,
                          const std::string& source, const std::string& name) {
  const std::string record = "data/" + ref.storage_key;
  if (!archive.hasRecord(record)) throw DataError(source + ": tensor '" + name + "' has no storage record " + record);
  auto [data, bytes] = archive.getRecord(record);
  const c10::ScalarType type = scalar_type(ref.storage_type, source, name);
  const int64_t elements = static_cast<int64_t>(bytes / c10::elementSize(type));
  int64_t last = ref.storage_offset;  // the furthest element the view reaches
  for (size_t d = 0; d < ref.sizes.size(); ++d) {
    if (ref.sizes[d] == 0) last = -1;
    if (last >= 0) last += (ref.sizes[d] - 1) * ref.strides[d];
  }
  if (ref.storage_offset < 0 || last >= elements)
    throw DataError(fmt::format("{}: tensor '{}' reaches past its storage of {} elements", source, name, elements));
  const torch::Tensor storage = torch::from_blob(data.get(), {elements}, torch::TensorOptions().dtype(type));
  return storage.as_strided(ref.sizes, ref.strides, ref.storage_offset).clone();
}

}  // namespace

void load_t2m_weights(const std::filesystem::path& path, Evaluator& model) {
  const std::string source = path.string();
  std::unique_ptr<caffe2::serialize::PyTorchStreamReader> archive;
  try {
    archive = std::make_unique<caffe2::serialize::PyTorchStreamReader>(source);
  } catch (const c10::Error& e) {
    throw DataError(source + ": not a torch.save file (a zip archive, torch >= 1.6): " +
                    std::string(e.what_without_backtrace()).substr(0, std::string(e.what_without_backtrace()).find('\n')));
  }
  if (!archive->hasRecord("data.pkl")) throw DataError(source + ": a zip archive without data.pkl, not a torch.save file");
  auto [pickle_data, pickle_bytes] = archive->getRecord("data.pkl");
  const PyValue root = parse_pickle(std::string(static_cast<const char*>(pickle_data.get()), pickle_bytes),
                                    source + " (data.pkl)", PickleKind::kTorchSave);
  const PyValue::Dict* top = root.get_if<PyValue::Dict>();
  if (!top) throw DataError(source + ": expected a dict of state dicts, got a " + root.type_name());
  const auto entry = [&](const PyValue::Dict& dict, const std::string& key) -> const PyValue* {
    for (const auto& [k, v] : dict)
      if (const std::string* s = k.get_if<std::string>(); s && *s == key) return &v;
    return nullptr;
  };
  torch::NoGradGuard no_grad;
  for (const auto& [key, module] : {std::pair<std::string, std::shared_ptr<torch::nn::Module>>{"text_encoder", model->text_encoder.ptr()},
                                    {"motion_encoder", model->motion_encoder.ptr()},
                                    {"movement_encoder", model->movement_encoder.ptr()}}) {
    const PyValue* found = entry(*top, key);
    const PyValue::Dict* state = found ? found->get_if<PyValue::Dict>() : nullptr;
    if (!state) throw DataError(source + ": no state dict '" + key + "'");
    std::set<std::string> expected;
    for (auto& p : module->named_parameters()) {
      const std::string name = p.key();
      expected.insert(name);
      const PyValue* value = entry(*state, name);
      const PyValue::TensorRef* ref = value ? value->get_if<PyValue::TensorRef>() : nullptr;
      if (!ref) throw DataError(source + ": missing tensor '" + key + "." + name + "'");
      const torch::Tensor tensor = materialize(*archive, *ref, source, key + "." + name);
      if (tensor.sizes() != p.value().sizes())
        throw DataError(fmt::format("{}: tensor '{}.{}' has shape {}, expected {}", source, key, name, tensor.sizes(),
                                    p.value().sizes()));
      p.value().copy_(tensor.to(torch::kFloat32));
    }
    for (const auto& [k, v] : *state) {
      const std::string* name = k.get_if<std::string>();
      if (!name || !expected.count(*name))
        throw DataError(source + ": unexpected entry '" + key + "." + (name ? *name : std::string(k.type_name())) + "'");
    }
  }
}

}  // namespace ms::eval
