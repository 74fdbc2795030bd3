// `rendernode render --local`: renders in this process, without a daemon.
#ifndef RENDERNODE_CLIENT_LOCAL_RENDER_H_
#define RENDERNODE_CLIENT_LOCAL_RENDER_H_

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace rendernode::client {

struct RenderOptions {
  std::string scene;
  std::string bundle_id;  // an uploaded bundle instead of `scene`
  std::optional<std::pair<int, int>> frames;
  std::optional<std::pair<int, int>> resolution;
  int spp = 0;
  int max_depth = 0;
  std::optional<uint64_t> seed;
  std::string out;
  std::string filter;  // "", "box" or "gaussian"
  int threads = 0;
  bool detach = false;
  std::string subdivision;  // "", "fixed", "quadtree", "kdtree" or "pixels"
  int priority = 0;
  double deadline = 0;
  int64_t memory_limit_mb = 0;
  std::optional<std::array<int, 4>> region;                              // x0, y0, x1, y1
  std::string technique;                                                 // empty: the scene's
  std::vector<std::pair<std::string, std::string>> technique_overrides;  // (object, technique)
  bool allow_idle_tests = false;  // the node may test cheaper choices on the frames when idle
  double max_error = 0;  // with a deadline: the error a decision applied to meet it may add
  std::optional<double> noise_threshold;  // adaptive sampling; unset: the scene's (0 = off)
  int min_spp = 0;                        // 0: the scene's
};

// Returns a process exit code (see cli.h).
int RenderLocally(const RenderOptions& options);

}  // namespace rendernode::client

#endif  // RENDERNODE_CLIENT_LOCAL_RENDER_H_
