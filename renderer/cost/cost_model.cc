#include "renderer/cost/cost_model.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <set>

#include <absl/strings/str_cat.h>
#include <embree3/rtcore.h>

#include "common/status_macros.h"
#include "renderer/camera/camera.h"
#include "renderer/cost/raster_counter.h"
#include "renderer/shade/shade_material.h"

namespace rendernode::renderer {
namespace {

// --- Shadow BVH (rtcBuildBVH) --------------------------------------------------------------

struct BvhNode {
  bool leaf = false;
  BvhNode* children[2] = {nullptr, nullptr};
  Aabb bounds[2];
  // Leaf contents: (geomID = object, primID = triangle) of up to kMaxLeafSize primitives.
  unsigned count = 0;
  unsigned objects[8];
  Aabb leaf_bounds;
};
constexpr unsigned kMaxLeafSize = 8;

void* CreateNode(RTCThreadLocalAllocator alloc, unsigned int, void*) {
  void* mem = rtcThreadLocalAlloc(alloc, sizeof(BvhNode), 16);
  return new (mem) BvhNode();
}

void SetChildren(void* node, void** children, unsigned int count, void*) {
  auto* n = static_cast<BvhNode*>(node);
  for (unsigned i = 0; i < count && i < 2; ++i)
    n->children[i] = static_cast<BvhNode*>(children[i]);
}

void SetBounds(void* node, const RTCBounds** bounds, unsigned int count, void*) {
  auto* n = static_cast<BvhNode*>(node);
  for (unsigned i = 0; i < count && i < 2; ++i) {
    n->bounds[i] = {{bounds[i]->lower_x, bounds[i]->lower_y, bounds[i]->lower_z},
                    {bounds[i]->upper_x, bounds[i]->upper_y, bounds[i]->upper_z}};
  }
}

void* CreateLeaf(RTCThreadLocalAllocator alloc,
                 const RTCBuildPrimitive* prims,
                 size_t count,
                 void*) {
  void* mem = rtcThreadLocalAlloc(alloc, sizeof(BvhNode), 16);
  auto* n = new (mem) BvhNode();
  n->leaf = true;
  n->count = static_cast<unsigned>(std::min<size_t>(count, kMaxLeafSize));
  Vec3 lo(std::numeric_limits<float>::max()), hi(-std::numeric_limits<float>::max());
  for (unsigned i = 0; i < n->count; ++i) {
    n->objects[i] = prims[i].geomID;
    lo = Min(lo, Vec3(prims[i].lower_x, prims[i].lower_y, prims[i].lower_z));
    hi = Max(hi, Vec3(prims[i].upper_x, prims[i].upper_y, prims[i].upper_z));
  }
  n->leaf_bounds = {lo, hi};
  return n;
}

struct Leaf {
  Aabb box;
  int triangles;
  std::set<int> materials;
};

void CollectLeaves(const BvhNode* node, const Scene& scene, std::vector<Leaf>* out) {
  if (node == nullptr)
    return;
  if (node->leaf) {
    Leaf leaf{node->leaf_bounds, static_cast<int>(node->count), {}};
    for (unsigned i = 0; i < node->count; ++i) {
      leaf.materials.insert(scene.objects[node->objects[i]].material);
    }
    out->push_back(std::move(leaf));
    return;
  }
  CollectLeaves(node->children[0], scene, out);
  CollectLeaves(node->children[1], scene, out);
}

// RAII for the device and BVH of one build.
struct ShadowBvh {
  RTCDevice device = nullptr;
  RTCBVH bvh = nullptr;
  ~ShadowBvh() {
    if (bvh)
      rtcReleaseBVH(bvh);
    if (device)
      rtcReleaseDevice(device);
  }
};

absl::StatusOr<std::vector<Leaf>> BuildLeaves(const Scene& scene,
                                              const std::vector<Vec3>& points,
                                              const std::vector<unsigned>& owners) {
  ShadowBvh shadow;
  shadow.device = rtcNewDevice(nullptr);
  if (shadow.device == nullptr) {
    return absl::InternalError("cannot create an Embree device for the shadow BVH");
  }
  shadow.bvh = rtcNewBVH(shadow.device);
  std::vector<RTCBuildPrimitive> prims(points.size() / 3);
  for (size_t t = 0; t < prims.size(); ++t) {
    const Vec3 lo = Min(points[3 * t], Min(points[3 * t + 1], points[3 * t + 2]));
    const Vec3 hi = Max(points[3 * t], Max(points[3 * t + 1], points[3 * t + 2]));
    prims[t] = {lo.x, lo.y, lo.z, owners[t], hi.x, hi.y, hi.z, static_cast<unsigned>(t)};
  }
  RTCBuildArguments args = rtcDefaultBuildArguments();
  args.byteSize = sizeof(args);
  args.buildQuality = RTC_BUILD_QUALITY_MEDIUM;  // binned SAH, like Embree's own builds
  args.maxBranchingFactor = 2;
  args.maxDepth = 1024;
  args.sahBlockSize = 1;
  args.minLeafSize = 1;
  args.maxLeafSize = kMaxLeafSize;
  args.traversalCost = 1.0f;
  args.intersectionCost = 1.0f;
  args.bvh = shadow.bvh;
  args.primitives = prims.data();  // the builder reorders this copy
  args.primitiveCount = prims.size();
  args.primitiveArrayCapacity = prims.size();
  args.createNode = CreateNode;
  args.setNodeChildren = SetChildren;
  args.setNodeBounds = SetBounds;
  args.createLeaf = CreateLeaf;
  args.userPtr = nullptr;
  void* root = rtcBuildBVH(&args);
  if (root == nullptr) {
    return absl::InternalError("rtcBuildBVH failed");
  }
  std::vector<Leaf> leaves;
  CollectLeaves(static_cast<const BvhNode*>(root), scene, &leaves);
  return leaves;
}

double MeanComponent(const Vec3& v) {
  return (v.x + v.y + v.z) / 3;
}

// Solves the square system m x = v (Gaussian elimination with pivoting); false if singular.
bool Solve(std::vector<std::vector<double>> m, std::vector<double> v, std::vector<double>* x) {
  const size_t n = v.size();
  for (size_t c = 0; c < n; ++c) {
    size_t pivot = c;
    for (size_t r = c + 1; r < n; ++r) {
      if (std::abs(m[r][c]) > std::abs(m[pivot][c]))
        pivot = r;
    }
    if (std::abs(m[pivot][c]) < 1e-300)
      return false;
    std::swap(m[c], m[pivot]);
    std::swap(v[c], v[pivot]);
    for (size_t r = 0; r < n; ++r) {
      if (r == c)
        continue;
      const double f = m[r][c] / m[c][c];
      for (size_t k = c; k < n; ++k)
        m[r][k] -= f * m[c][k];
      v[r] -= f * v[c];
    }
  }
  x->resize(n);
  for (size_t i = 0; i < n; ++i)
    (*x)[i] = v[i] / m[i][i];
  return true;
}

}  // namespace

double BuiltinMaterialCost::Cost(const Material& material,
                                 const Scene& scene,
                                 const RenderSettings& settings) const {
  // Eq. 5 as this integrator runs it. Eq. 6's reflection/refraction weights (a heuristic of
  // IOR and light distance) are replaced by the probability that a path continues at all,
  // which is what decides how many rays a vertex costs here.
  const double cap = settings.max_depth;
  double continuation = 0;  // probability that a path goes on from this material
  bool delta = false;
  const bool varying =
      material.shader != nullptr &&
      (material.shader->program().output(ShadeOutput::kBaseColor) >= 0 &&
       !material.shader->program().ConstantOutput(ShadeOutput::kBaseColor, nullptr));
  switch (material.type) {
    case MaterialType::kDiffuse:
      continuation =
          material.base_color_texture || varying ? 0.5 : MeanComponent(material.base_color);
      break;
    case MaterialType::kConductor: {
      const double f0 = MeanComponent(material.base_color);
      continuation = f0 + (1 - f0) / 21;  // hemispherical average of Schlick's Fresnel
      delta = material.roughness * material.roughness < 1e-3;
      break;
    }
    case MaterialType::kDielectric:
      continuation = 0.95;  // glass reflects or transmits: paths go on (through two interfaces)
      delta = material.roughness * material.roughness < 1e-3;
      break;
    case MaterialType::kInterface:
      continuation = 0.999;  // paths cross it without a bounce
      delta = true;
      break;
  }
  continuation = std::min(continuation, 0.999);
  const double chain = std::min(cap, 1 / (1 - continuation));  // expected interactions
  const double rays_per_interaction = delta || scene.lights.empty() ? 1 : 2;  // + shadow ray
  // A shade tree is evaluated at every interaction: its static cost (weighted ops and texture
  // fetches, StaticCost) in ray-equivalents.
  const double shading =
      material.shader != nullptr ? material.shader->static_cost() * kShadeOpRayCost : 0;
  return (1 + chain * (rays_per_interaction + shading)) * settings.samples_per_pixel;
}

absl::StatusOr<ComplexityFeatures> ComputeComplexity(const Scene& scene,
                                                     int frame,
                                                     const RenderSettings& settings,
                                                     const MaterialCostModel& materials) {
  const auto start = std::chrono::steady_clock::now();
  const float f = static_cast<float>(frame);
  std::vector<Vec3> points;
  std::vector<unsigned> owners;
  Vec3 lo(std::numeric_limits<float>::max()), hi(-std::numeric_limits<float>::max());
  for (size_t o = 0; o < scene.objects.size(); ++o) {
    const Object& object = scene.objects[o];
    const Transform xf = object.TransformAt(f);
    for (const auto& tri : object.mesh->triangles) {
      for (int k = 0; k < 3; ++k) {
        points.push_back(xf.Point(object.mesh->positions[tri[k]]));
        lo = Min(lo, points.back());
        hi = Max(hi, points.back());
      }
      owners.push_back(static_cast<unsigned>(o));
    }
  }
  ComplexityFeatures out;
  out.width = settings.width;
  out.height = settings.height;
  const size_t pixels = static_cast<size_t>(settings.width) * static_cast<size_t>(settings.height);
  out.n_t.assign(pixels, 0);
  out.n_a.assign(pixels, 0);
  out.n_at.assign(pixels, 0);
  out.m.assign(pixels, 0);
  out.triangles = static_cast<int>(owners.size());
  out.samples_per_pixel = settings.samples_per_pixel;
  if (owners.empty()) {
    return out;
  }
  const CameraModel view(scene.camera, settings.width, settings.height, f);
  const float extent = std::max(1e-3f, Length(hi - lo));
  const float far_plane = Length(view.pose().position - (lo + hi) * 0.5f) + extent;
  const Mat4 vp = view.ViewProjection(1e-4f * far_plane, far_plane);
  RN_ASSIGN_OR_RETURN(std::unique_ptr<RasterCounter> raster,
                      RasterCounter::Create(settings.width, settings.height));
  RN_ASSIGN_OR_RETURN(RasterCounter::Result n_t, raster->CountTriangles(points, {}, vp));
  out.n_t = std::move(n_t.per_pixel);

  RN_ASSIGN_OR_RETURN(const std::vector<Leaf> leaves, BuildLeaves(scene, points, owners));
  out.leaves = static_cast<int>(leaves.size());
  std::vector<Aabb> boxes;
  for (const Leaf& leaf : leaves)
    boxes.push_back(leaf.box);
  std::vector<uint32_t> footprints;
  RN_ASSIGN_OR_RETURN(RasterCounter::Result n_a,
                      raster->CountBoxes(boxes, {}, vp, view.pose().position, &footprints));
  out.n_a = std::move(n_a.per_pixel);
  std::vector<float> tri_density(leaves.size()), material_density(leaves.size());
  for (size_t i = 0; i < leaves.size(); ++i) {
    const float area = static_cast<float>(std::max<uint32_t>(1, footprints[i]));
    double cost = 0;
    for (int mat : leaves[i].materials) {
      cost += materials.Cost(scene.materials[static_cast<size_t>(mat)], scene, settings);
    }
    tri_density[i] = static_cast<float>(leaves[i].triangles) / area;
    material_density[i] = static_cast<float>(cost) / area;
  }
  RN_ASSIGN_OR_RETURN(RasterCounter::Result n_at,
                      raster->CountBoxes(boxes, tri_density, vp, view.pose().position, nullptr));
  out.n_at = std::move(n_at.per_pixel);
  RN_ASSIGN_OR_RETURN(RasterCounter::Result m, raster->CountBoxes(boxes, material_density, vp,
                                                                  view.pose().position, nullptr));
  out.m = std::move(m.per_pixel);
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

std::vector<float> PredictCost(const ComplexityFeatures& x, const CostConstants& c) {
  std::vector<float> cost(x.n_t.size());
  for (size_t i = 0; i < cost.size(); ++i) {
    const double g = c.t_t * (x.n_t[i] + x.n_at[i]) + c.t_a * x.n_a[i];  // Eq. 4
    cost[i] = static_cast<float>(c.k_geo * g + c.k_mat * x.m[i] +        // Eq. 1
                                 c.t_sample * x.samples_per_pixel);      // every sample's base
  }
  return cost;
}

std::vector<double> NonNegativeLeastSquares(const std::vector<std::vector<double>>& rows,
                                            const std::vector<double>& b) {
  const size_t n = rows.empty() ? 0 : rows[0].size();
  std::vector<double> best(n, 0.0);
  double best_residual = std::numeric_limits<double>::infinity();
  // The NNLS optimum is the unconstrained optimum on some subset of the variables with all
  // its coefficients non-negative: try every subset (n <= 4 here).
  for (unsigned mask = 0; mask < (1u << n); ++mask) {
    std::vector<size_t> vars;
    for (size_t j = 0; j < n; ++j) {
      if (mask & (1u << j))
        vars.push_back(j);
    }
    std::vector<double> x(n, 0.0);
    if (!vars.empty()) {
      std::vector<std::vector<double>> ata(vars.size(), std::vector<double>(vars.size(), 0));
      std::vector<double> atb(vars.size(), 0);
      for (size_t r = 0; r < rows.size(); ++r) {
        for (size_t a = 0; a < vars.size(); ++a) {
          atb[a] += rows[r][vars[a]] * b[r];
          for (size_t c = 0; c < vars.size(); ++c)
            ata[a][c] += rows[r][vars[a]] * rows[r][vars[c]];
        }
      }
      std::vector<double> sol;
      if (!Solve(ata, atb, &sol))
        continue;
      if (std::any_of(sol.begin(), sol.end(), [](double v) { return v < 0; }))
        continue;
      for (size_t a = 0; a < vars.size(); ++a)
        x[vars[a]] = sol[a];
    }
    double residual = 0;
    for (size_t r = 0; r < rows.size(); ++r) {
      double p = 0;
      for (size_t j = 0; j < n; ++j)
        p += rows[r][j] * x[j];
      residual += (p - b[r]) * (p - b[r]);
    }
    if (residual < best_residual) {
      best_residual = residual;
      best = x;
    }
  }
  return best;
}

void TileFeatureRows(const ComplexityFeatures& x,
                     const std::vector<float>& measured,
                     int tile,
                     std::vector<std::vector<double>>* rows,
                     std::vector<double>* b) {
  for (int ty = 0; ty < x.height; ty += tile) {
    for (int tx = 0; tx < x.width; tx += tile) {
      double tri = 0, leaves = 0, mat = 0, samples = 0, time = 0;
      for (int y = ty; y < std::min(x.height, ty + tile); ++y) {
        for (int px = tx; px < std::min(x.width, tx + tile); ++px) {
          const size_t i = static_cast<size_t>(y) * x.width + px;
          tri += x.n_t[i] + x.n_at[i];
          leaves += x.n_a[i];
          mat += x.m[i];
          samples += x.samples_per_pixel;
          time += measured[i];
        }
      }
      rows->push_back({tri, leaves, mat, samples});
      b->push_back(time);
    }
  }
}

CostConstants ConstantsFromCoefficients(const std::vector<double>& beta) {
  CostConstants c;
  c.k_geo = 1;
  c.t_t = beta[0];
  c.t_a = beta[1];
  c.k_mat = beta[2];
  c.t_sample = beta[3];
  return c;
}

absl::StatusOr<CostConstants> FitCostConstants(const ComplexityFeatures& x,
                                               const std::vector<float>& measured,
                                               int tile) {
  if (measured.size() != x.n_t.size() || measured.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("measured time map has ", measured.size(),
                                                   " pixels, the features ", x.n_t.size()));
  }
  std::vector<std::vector<double>> rows;
  std::vector<double> b;
  TileFeatureRows(x, measured, tile, &rows, &b);
  return ConstantsFromCoefficients(NonNegativeLeastSquares(rows, b));
}

CostConstants ThesisUpdate(const CostConstants& old,
                           const ComplexityFeatures& x,
                           double measured_seconds) {
  double geo = 0, mat = 0;
  for (size_t i = 0; i < x.n_t.size(); ++i) {
    geo += old.t_t * (x.n_t[i] + x.n_at[i]) + old.t_a * x.n_a[i];
    mat += x.m[i];
  }
  CostConstants c = old;
  if (geo > 0)
    c.k_geo = std::max(0.0, (measured_seconds - old.k_mat * mat) / geo);  // Eq. 2
  if (mat > 0)
    c.k_mat = std::max(0.0, (measured_seconds - old.k_geo * geo) / mat);  // Eq. 3
  const double scale = c.k_geo + c.k_mat;
  if (scale > 0) {
    c.k_geo /= scale;
    c.k_mat /= scale;
  }
  return c;
}

}  // namespace rendernode::renderer
