// Feeds arbitrary bytes to the shade-tree compiler as a material graph (JSON), with the scene's
// shader_blocks taken from the same text when it is an object holding them. Invariant: the
// compiler returns located errors or a program whose evaluation cost is within the bound; it
// never crashes, recurses without bound or hangs.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include <nlohmann/json.hpp>

#include "common/json_text.h"
#include "renderer/shade/shade_tree.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using nlohmann::json;
  namespace r = rendernode::renderer;
  json graph;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  if (!rendernode::ParseJsonText(text, "fuzz.json", &graph).ok()) {
    return 0;
  }
  r::ShadeBlockLibrary blocks;
  if (graph.is_object() && graph.contains("shader_blocks") && graph["shader_blocks"].is_array()) {
    for (const json& b : graph["shader_blocks"]) {
      if (b.is_object() && b.contains("name") && b["name"].is_string()) {
        blocks[b["name"].get<std::string>()] = &b;
      }
    }
  }
  r::ShadeCompileOptions options;
  options.file = "fuzz.json";
  options.where = "graph";
  options.blocks = &blocks;
  absl::StatusOr<r::ShadeCompileResult> compiled = r::CompileShadeGraph(graph, options);
  if (compiled.ok() && r::StaticCost(compiled->program) > options.max_cost) {
    std::abort();  // the bound was not applied
  }
  return 0;
}
