#include <vector>

#include "renderer/shade/graph_vocabulary.h"
#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer {

void EliminateDeadCode(ShadeProgram* program) {
  ShadeProgram& p = *program;
  std::vector<bool> live(p.instrs.size(), false);
  // Per region, which results are needed.
  std::vector<std::vector<bool>> live_results(p.regions.size());
  for (size_t r = 0; r < p.regions.size(); ++r) {
    live_results[r].assign(p.regions[r].results.size(), false);
  }
  std::vector<int> work;
  auto mark = [&](int id) {
    if (id >= 0 && !live[static_cast<size_t>(id)]) {
      live[static_cast<size_t>(id)] = true;
      work.push_back(id);
    }
  };
  for (int id : p.outputs) {
    mark(id);
  }
  auto need_result = [&](int region, size_t k) {
    auto& lr = live_results[static_cast<size_t>(region)];
    if (lr[k]) {
      return;
    }
    lr[k] = true;
    const ShadeRegion& r = p.regions[static_cast<size_t>(region)];
    mark(r.results[k][0]);
    mark(r.results[k][1]);
  };
  // The kIf/kFor instruction of each region, found from the schedule.
  std::vector<int> region_instr(p.regions.size(), -1);
  std::function<void(const ShadeBlock&)> find = [&](const ShadeBlock& b) {
    for (int id : b) {
      const ShadeInstr& in = p.instrs[static_cast<size_t>(id)];
      if (in.op == ShadeOp::kIf || in.op == ShadeOp::kFor) {
        region_instr[static_cast<size_t>(in.region)] = id;
        for (const ShadeBlock& inner : p.regions[static_cast<size_t>(in.region)].blocks) {
          find(inner);
        }
      }
    }
  };
  find(p.body);
  while (!work.empty()) {
    const int id = work.back();
    work.pop_back();
    const ShadeInstr& in = p.instrs[static_cast<size_t>(id)];
    for (int a : in.args) {
      mark(a);
    }
    if (in.op == ShadeOp::kRegionResult || in.op == ShadeOp::kLoopCarried) {
      need_result(in.region, static_cast<size_t>(in.imm[0]));
      mark(region_instr[static_cast<size_t>(in.region)]);
    }
    if (in.op == ShadeOp::kLoopIndex) {
      mark(region_instr[static_cast<size_t>(in.region)]);
    }
  }
  // Rebuild in schedule order.
  ShadeProgram out;
  out.textures.clear();
  std::vector<int> new_id(p.instrs.size(), -1);
  std::vector<int> new_texture(p.textures.size(), -1);
  std::vector<int> new_region(p.regions.size(), -1);
  std::vector<std::vector<int>> new_result(p.regions.size());
  std::function<ShadeBlock(const ShadeBlock&)> rebuild = [&](const ShadeBlock& b) {
    ShadeBlock nb;
    for (int id : b) {
      if (!live[static_cast<size_t>(id)]) {
        continue;
      }
      ShadeInstr in = p.instrs[static_cast<size_t>(id)];
      for (int& a : in.args) {
        if (a >= 0) {
          a = new_id[static_cast<size_t>(a)];
        }
      }
      if (in.texture >= 0) {
        int& t = new_texture[static_cast<size_t>(in.texture)];
        if (t < 0) {
          t = static_cast<int>(out.textures.size());
          out.textures.push_back(p.textures[static_cast<size_t>(in.texture)]);
        }
        in.texture = t;
      }
      if (in.op == ShadeOp::kIf || in.op == ShadeOp::kFor) {
        const auto r = static_cast<size_t>(in.region);
        new_region[r] = static_cast<int>(out.regions.size());
        out.regions.emplace_back();
        auto& map = new_result[r];
        map.assign(p.regions[r].results.size(), -1);
        int next = 0;
        for (size_t k = 0; k < map.size(); ++k) {
          if (live_results[r][k]) {
            map[k] = next++;
          }
        }
      }
      if (in.region >= 0) {
        const auto r = static_cast<size_t>(in.region);
        if (in.op == ShadeOp::kRegionResult || in.op == ShadeOp::kLoopCarried) {
          in.imm[0] = static_cast<float>(new_result[r][static_cast<size_t>(in.imm[0])]);
        }
        in.region = new_region[r];
      }
      // Loop-carried values are defined before the body runs, so the body's results may refer
      // to them; everything else is defined where it stands.
      new_id[static_cast<size_t>(id)] = static_cast<int>(out.instrs.size());
      out.instrs.push_back(in);
      nb.push_back(new_id[static_cast<size_t>(id)]);
      if (in.op == ShadeOp::kIf || in.op == ShadeOp::kFor) {
        const auto r = static_cast<size_t>(p.instrs[static_cast<size_t>(id)].region);
        const ShadeRegion& old = p.regions[r];
        ShadeRegion nr;
        nr.kind = old.kind;
        nr.count = old.count;
        // An if's condition and a for's initial values come before the region; its results
        // are defined in the blocks.
        for (const ShadeBlock& inner : old.blocks) {
          nr.blocks.push_back(rebuild(inner));
        }
        for (size_t k = 0; k < old.results.size(); ++k) {
          if (live_results[r][k]) {
            nr.results.push_back({new_id[static_cast<size_t>(old.results[k][0])],
                                  new_id[static_cast<size_t>(old.results[k][1])]});
          }
        }
        out.regions[static_cast<size_t>(new_region[r])] = std::move(nr);
      }
    }
    return nb;
  };
  out.body = rebuild(p.body);
  for (size_t o = 0; o < p.outputs.size(); ++o) {
    out.outputs[o] = p.outputs[o] >= 0 ? new_id[static_cast<size_t>(p.outputs[o])] : -1;
  }
  *program = std::move(out);
}

}  // namespace rendernode::renderer
