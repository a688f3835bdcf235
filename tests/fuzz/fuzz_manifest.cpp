// libFuzzer harness of the manifest parser (ooc/store/manifest.h): the input is the text of a
// manifest.json, read by manifest_from_json() and, as the metadata section of a chunk file is,
// by file_metadata_from_json(). What parses must write back and parse again to the same text
// (the writer and the reader agree on everything they accept).
#include <optional>

#include "ooc/store/manifest.h"
#include "tests/fuzz/fuzz_util.h"

using namespace meshpipe;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::single_thread();
  const std::string text(reinterpret_cast<const char*>(data), size);

  std::optional<Manifest> m;
  try {
    m = manifest_from_json(text, "fuzz/manifest.json");
  } catch (const Error&) {
  }
  if (m) {
    const std::string once = manifest_to_json(*m);
    const std::string twice = manifest_to_json(manifest_from_json(once, "fuzz/again.json"));
    FUZZ_CHECK(once == twice, "manifest_to_json(manifest_from_json(json)) is not a fixed point");
  }

  std::optional<FileMetadata> f;
  try {
    f = file_metadata_from_json(text, "fuzz/metadata.json");
  } catch (const Error&) {
  }
  if (f) {
    const std::string once = file_metadata_to_json(*f);
    const std::string twice = file_metadata_to_json(file_metadata_from_json(once, "fuzz/again"));
    FUZZ_CHECK(once == twice, "file_metadata_to_json(file_metadata_from_json(json)) differs");
  }
  return 0;
}
