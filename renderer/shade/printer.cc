// A compiled program as text (ShadeProgram::Dump) and back as a graph (ShadeProgram::ToGraph).
#include <map>
#include <string>
#include <vector>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <absl/strings/str_join.h>
#include <nlohmann/json.hpp>

#include "renderer/shade/graph_vocabulary.h"
#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer {
using nlohmann::json;
namespace {

std::string Imm(const ShadeInstr& in) {
  std::vector<std::string> parts;
  for (int i = 0; i < Width(in.type); ++i) {
    parts.push_back(absl::StrCat(in.imm[static_cast<size_t>(i)]));
  }
  return absl::StrJoin(parts, " ");
}

void DumpBlock(const ShadeProgram& p, const ShadeBlock& b, int depth, std::string* out) {
  const std::string indent(static_cast<size_t>(2 * depth), ' ');
  for (int id : b) {
    const ShadeInstr& in = p.instrs[static_cast<size_t>(id)];
    absl::StrAppend(out, indent, "%", id, " = ", OpName(in.op), " ", TypeName(in.type));
    for (int a : in.args) {
      if (a >= 0) {
        absl::StrAppend(out, " %", a);
      }
    }
    switch (in.op) {
      case ShadeOp::kConstant:
        absl::StrAppend(out, " ", Imm(in));
        break;
      case ShadeOp::kInput:
        absl::StrAppend(out, " ", kInputNames[static_cast<size_t>(in.imm[0])]);
        break;
      case ShadeOp::kComponent:
      case ShadeOp::kRegionResult:
      case ShadeOp::kLoopCarried:
        absl::StrAppend(out, " #", in.imm[0]);
        break;
      case ShadeOp::kTexture:
        absl::StrAppend(out, " ", p.textures[static_cast<size_t>(in.texture)].file, " ",
                        ColorSpaceName(p.textures[static_cast<size_t>(in.texture)].color));
        break;
      default:
        break;
    }
    if (in.region >= 0) {
      absl::StrAppend(out, " region ", in.region);
    }
    absl::StrAppend(out, "\n");
    if (in.op == ShadeOp::kIf || in.op == ShadeOp::kFor) {
      const ShadeRegion& r = p.regions[static_cast<size_t>(in.region)];
      if (in.op == ShadeOp::kFor) {
        absl::StrAppend(out, indent, "  count ", r.count, "\n");
      }
      for (size_t k = 0; k < r.blocks.size(); ++k) {
        absl::StrAppend(out, indent, k == 0 ? "  {\n" : "  } else {\n");
        DumpBlock(p, r.blocks[k], depth + 2, out);
      }
      absl::StrAppend(out, indent, "  }\n");
      for (size_t k = 0; k < r.results.size(); ++k) {
        absl::StrAppend(out, indent, "  result #", k, " = %", r.results[k][0], " %",
                        r.results[k][1], "\n");
      }
    }
  }
}

std::string Ref(int id) {
  return absl::StrCat("v", id);
}

std::string ResultName(size_t k) {
  return absl::StrFormat("r%03d", k);
}

// `names`: how values that are not nodes of their own are referred to (region results, loop
// variables); a body gets a copy, so its names do not leak out.
json BlockToGraph(const ShadeProgram& p, const ShadeBlock& b, std::map<int, std::string>* names) {
  json nodes = json::array();
  auto ref = [&](int id) -> json {
    if (const auto it = names->find(id); it != names->end()) {
      return it->second;
    }
    return Ref(id);
  };
  for (int id : b) {
    const ShadeInstr& in = p.instrs[static_cast<size_t>(id)];
    json n = {{"id", Ref(id)}};
    switch (in.op) {
      case ShadeOp::kLoopIndex:
      case ShadeOp::kLoopCarried:
      case ShadeOp::kRegionResult:
        continue;  // named through `names`
      case ShadeOp::kConstant: {
        n["op"] = "constant";
        if (in.type == ShadeType::kFloat) {
          n["value"] = in.imm[0];
        } else {
          json v = json::array();
          for (int i = 0; i < Width(in.type); ++i) {
            v.push_back(in.imm[static_cast<size_t>(i)]);
          }
          n["value"] = v;
        }
        break;
      }
      case ShadeOp::kInput:
        n["op"] = kInputNames[static_cast<size_t>(in.imm[0])];
        break;
      case ShadeOp::kSplat:
        n["op"] = "splat";
        n["type"] = TypeName(in.type);
        n["inputs"] = {{"x", ref(in.args[0])}};
        break;
      case ShadeOp::kTexture: {
        const ShadeTextureRef& t = p.textures[static_cast<size_t>(in.texture)];
        n["op"] = "texture";
        n["file"] = t.file;
        n["colorspace"] = ColorSpaceName(t.color);
        n["inputs"] = {{"uv", ref(in.args[0])}};
        break;
      }
      case ShadeOp::kComponent:
        n["op"] = "component";
        n["index"] = static_cast<int>(in.imm[0]);
        n["inputs"] = {{"x", ref(in.args[0])}};
        break;
      case ShadeOp::kIf:
      case ShadeOp::kFor: {
        const ShadeRegion& r = p.regions[static_cast<size_t>(in.region)];
        std::map<int, std::string> inner = *names;
        for (size_t k = 0; k < p.instrs.size(); ++k) {
          const ShadeInstr& x = p.instrs[k];
          if (x.region != in.region) {
            continue;
          }
          const auto slot = static_cast<size_t>(x.imm[0]);
          if (x.op == ShadeOp::kLoopCarried) {
            inner[static_cast<int>(k)] = ResultName(slot);
          } else if (x.op == ShadeOp::kLoopIndex) {
            inner[static_cast<int>(k)] = "index";
          }
        }
        auto body = [&](size_t block, size_t side) {
          std::map<int, std::string> scope = inner;
          json g = BlockToGraph(p, r.blocks[block], &scope);
          json outs = json::object();
          for (size_t k = 0; k < r.results.size(); ++k) {
            const int v = r.results[k][side];
            outs[ResultName(k)] = scope.contains(v) ? json(scope.at(v)) : json(Ref(v));
          }
          g["outputs"] = outs;
          return g;
        };
        if (in.op == ShadeOp::kIf) {
          n["op"] = "if";
          n["condition"] = ref(in.args[0]);
          n["then"] = body(0, 0);
          n["else"] = body(1, 1);
        } else {
          n["op"] = "for";
          n["count"] = r.count;
          json acc = json::object();
          for (size_t k = 0; k < r.results.size(); ++k) {
            acc[ResultName(k)] = ref(r.results[k][0]);
          }
          n["accumulators"] = acc;
          n["body"] = body(0, 1);
        }
        // Later references to the results are "vN.rK".
        for (size_t k = 0; k < p.instrs.size(); ++k) {
          const ShadeInstr& x = p.instrs[k];
          if (x.region == in.region && x.op == ShadeOp::kRegionResult) {
            (*names)[static_cast<int>(k)] =
                absl::StrCat(Ref(id), ".", ResultName(static_cast<size_t>(x.imm[0])));
          }
        }
        break;
      }
      case ShadeOp::kCombine:
        n["op"] = in.type == ShadeType::kVec2 ? "vec2" : "vec3";
        [[fallthrough]];
      default: {
        const OpSpec* spec = nullptr;
        for (const OpSpec& s : Specs()) {
          if (s.op == in.op && (in.op != ShadeOp::kCombine || n["op"] == s.name)) {
            spec = &s;
            break;
          }
        }
        n["op"] = spec->name;
        json inputs = json::object();
        for (size_t i = 0; i < spec->inputs.size(); ++i) {
          inputs[spec->inputs[i]] = ref(in.args[i]);
        }
        n["inputs"] = inputs;
        break;
      }
    }
    nodes.push_back(n);
  }
  return {{"nodes", nodes}};
}

}  // namespace

std::string ShadeProgram::Dump() const {
  std::string out;
  DumpBlock(*this, body, 0, &out);
  for (size_t o = 0; o < outputs.size(); ++o) {
    if (outputs[o] >= 0) {
      absl::StrAppend(&out, kOutputNames[o], " = %", outputs[o], "\n");
    }
  }
  return out;
}

json ShadeProgram::ToGraph() const {
  std::map<int, std::string> names;
  json g = BlockToGraph(*this, body, &names);
  json outs = json::object();
  for (size_t o = 0; o < outputs.size(); ++o) {
    if (outputs[o] >= 0) {
      outs[kOutputNames[o]] = names.contains(outputs[o]) ? names.at(outputs[o]) : Ref(outputs[o]);
    }
  }
  g["outputs"] = outs;
  return g;
}

}  // namespace rendernode::renderer
