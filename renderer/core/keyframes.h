// Keyframe lookup shared by every animated quantity (camera keys, rigid object keys).
#ifndef RENDERNODE_RENDERER_CORE_KEYFRAMES_H_
#define RENDERNODE_RENDERER_CORE_KEYFRAMES_H_

#include <algorithm>
#include <cstddef>
#include <vector>

namespace rendernode::renderer {

// Finds the keys bracketing `frame` and the interpolation parameter between them; `Key` has a
// `float frame` and `keys` is sorted by it. Clamped outside the keyed range.
template <typename Key>
void BracketKeys(const std::vector<Key>& keys, float frame, size_t* lo, size_t* hi, float* t) {
  *lo = 0;
  *hi = 0;
  *t = 0;
  if (keys.size() < 2 || frame <= keys.front().frame) {
    return;
  }
  if (frame >= keys.back().frame) {
    *lo = *hi = keys.size() - 1;
    return;
  }
  const auto it = std::upper_bound(keys.begin(), keys.end(), frame,
                                   [](float f, const Key& k) { return f < k.frame; });
  *hi = static_cast<size_t>(it - keys.begin());
  *lo = *hi - 1;
  *t = (frame - keys[*lo].frame) / (keys[*hi].frame - keys[*lo].frame);
}

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_CORE_KEYFRAMES_H_
