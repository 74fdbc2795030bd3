#include "renderer/techniques/irradiance_cache/irradiance_records.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>

#include <absl/strings/str_cat.h>

#include "common/status_macros.h"
#include "common/temp_file.h"

namespace rendernode::renderer {
namespace {

// sqrt(1 - cos 10deg): normals further apart than 10 degrees never share a record.
constexpr float kNormalTolerance = 0.1232568f;
// Records reaching further than this many cells are scanned for every lookup instead.
constexpr float kMaxCellsPerRecord = 4;
constexpr char kMagic[8] = {'R', 'N', 'I', 'R', 'C', 'v', '1', '\n'};
// p, n, e, grad_r (9), grad_t (9), radius, reach, visibility: floats; frame: int32.
constexpr size_t kRecordFloats = 3 + 3 + 3 + 9 + 9 + 3;
constexpr size_t kRecordBytes = kRecordFloats * 4 + 4;

int CellIndex(float v, float cell) {
  return static_cast<int>(std::floor(std::clamp(v / cell, -1.0e6f, 1.0e6f)));
}

}  // namespace

float IrradianceRecords::Rho(const IrradianceRecord& r, const IrradianceLookup& lookup) const {
  const float footprint = lookup.pixel_spread * Length(r.p - lookup.eye);
  const float rho = std::clamp(lookup.accuracy * r.radius, lookup.min_pixels * footprint,
                               lookup.max_pixels * footprint);
  return std::min(rho, r.reach);
}

uint64_t IrradianceRecords::Key(int x, int y, int z) const {
  constexpr uint64_t kMask = (uint64_t{1} << 21) - 1;
  return ((static_cast<uint64_t>(x) & kMask) << 42) | ((static_cast<uint64_t>(y) & kMask) << 21) |
         (static_cast<uint64_t>(z) & kMask);
}

template <typename Visit>
void IrradianceRecords::ForEachNear(const Vec3& p, float radius, Visit visit) const {
  for (const uint32_t i : large_) {
    visit(i);
  }
  const int x0 = CellIndex(p.x - radius, cell_), x1 = CellIndex(p.x + radius, cell_);
  const int y0 = CellIndex(p.y - radius, cell_), y1 = CellIndex(p.y + radius, cell_);
  const int z0 = CellIndex(p.z - radius, cell_), z1 = CellIndex(p.z + radius, cell_);
  for (int z = z0; z <= z1; ++z) {
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        const auto it = grid_.find(Key(x, y, z));
        if (it != grid_.end()) {
          for (const uint32_t i : it->second) {
            visit(i);
          }
        }
      }
    }
  }
}

bool IrradianceRecords::Interpolate(const Vec3& p,
                                    const Vec3& n,
                                    const IrradianceLookup& lookup,
                                    Vec3* e) const {
  Vec3 sum(0);
  float weights = 0;
  ForEachNear(p, 0, [&](uint32_t index) {
    const IrradianceRecord& r = records_[index];
    const float rho = Rho(r, lookup);
    const Vec3 d = p - r.p;
    const float cos_n = Dot(n, r.n);
    if (!(rho > 0) || cos_n <= 0 || Dot(d, n + r.n) * 0.5f < -0.05f * rho) {
      return;  // facing away, or the record lies in front of p
    }
    const float w =
        1 - std::max(Length(d) / rho, std::sqrt(std::max(0.0f, 1 - cos_n)) / kNormalTolerance);
    if (w <= 0) {
      return;
    }
    const Vec3 axis = Cross(r.n, n);
    const Vec3 value(r.e.x + Dot(axis, r.grad_r[0]) + Dot(d, r.grad_t[0]),
                     r.e.y + Dot(axis, r.grad_r[1]) + Dot(d, r.grad_t[1]),
                     r.e.z + Dot(axis, r.grad_r[2]) + Dot(d, r.grad_t[2]));
    sum += Max(value, Vec3(0)) * w;
    weights += w;
  });
  if (weights < lookup.min_weight) {
    return false;
  }
  *e = sum / weights;
  return true;
}

void IrradianceRecords::File(uint32_t index) {
  const IrradianceRecord& r = records_[index];
  if (r.reach > kMaxCellsPerRecord * cell_) {
    large_.push_back(index);
    return;
  }
  const int x0 = CellIndex(r.p.x - r.reach, cell_), x1 = CellIndex(r.p.x + r.reach, cell_);
  const int y0 = CellIndex(r.p.y - r.reach, cell_), y1 = CellIndex(r.p.y + r.reach, cell_);
  const int z0 = CellIndex(r.p.z - r.reach, cell_), z1 = CellIndex(r.p.z + r.reach, cell_);
  for (int z = z0; z <= z1; ++z) {
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        grid_[Key(x, y, z)].push_back(index);
      }
    }
  }
}

void IrradianceRecords::Add(IrradianceRecord record, const IrradianceLookup& lookup) {
  // Neighbour clamping: no radius may exceed a neighbour's plus their distance, both ways.
  ForEachNear(record.p, 0, [&](uint32_t index) {
    IrradianceRecord& other = records_[index];
    const float d = Length(other.p - record.p);
    record.radius = std::min(record.radius, other.radius + d);
    other.radius = std::min(other.radius, record.radius + d);
  });
  const float footprint = lookup.pixel_spread * Length(record.p - lookup.eye);
  record.reach = std::clamp(lookup.accuracy * record.radius, lookup.min_pixels * footprint,
                            lookup.max_pixels * footprint);
  records_.push_back(record);
  File(static_cast<uint32_t>(records_.size() - 1));
}

size_t IrradianceRecords::Invalidate(const std::vector<Bounds3>& moved, float tolerance) {
  if (moved.empty()) {
    return 0;
  }
  std::vector<IrradianceRecord> kept;
  for (const IrradianceRecord& r : records_) {
    bool touched = false;
    for (const Bounds3& b : moved) {
      const float d = Length(Min(Max(r.p, b.lo), b.hi) - r.p);
      const float size = 0.5f * Length(b.hi - b.lo);
      // Inside the ball, and large enough as seen from the record to matter.
      touched = touched || (d <= r.visibility && (d <= 0 || size * size > tolerance * d * d));
    }
    if (!touched) {
      kept.push_back(r);
    }
  }
  const size_t dropped = records_.size() - kept.size();
  Refile(std::move(kept));
  return dropped;
}

size_t IrradianceRecords::KeepNewest(size_t count) {
  if (records_.size() <= count) {
    return 0;
  }
  std::vector<IrradianceRecord> kept = records_;
  std::stable_sort(
      kept.begin(), kept.end(),
      [](const IrradianceRecord& a, const IrradianceRecord& b) { return a.frame > b.frame; });
  kept.resize(count);
  const size_t dropped = records_.size() - count;
  Refile(std::move(kept));
  return dropped;
}

void IrradianceRecords::Refile(std::vector<IrradianceRecord> kept) {
  records_ = std::move(kept);
  grid_.clear();
  large_.clear();
  for (uint32_t i = 0; i < records_.size(); ++i) {
    File(i);
  }
}

absl::Status IrradianceRecords::Write(const std::string& path,
                                      const std::string& scene_hash,
                                      int frame) const {
  std::string bytes(kMagic, sizeof(kMagic));
  auto put = [&](const void* data, size_t size) {
    bytes.append(static_cast<const char*>(data), size);
  };
  const uint32_t hash_size = static_cast<uint32_t>(scene_hash.size());
  put(&hash_size, 4);
  put(scene_hash.data(), scene_hash.size());
  const int32_t f = frame;
  put(&f, 4);
  const uint64_t count = records_.size();
  put(&count, 8);
  for (const IrradianceRecord& r : records_) {
    std::array<float, kRecordFloats> v{};
    size_t k = 0;
    for (const Vec3* x : {&r.p, &r.n, &r.e, &r.grad_r[0], &r.grad_r[1], &r.grad_r[2], &r.grad_t[0],
                          &r.grad_t[1], &r.grad_t[2]}) {
      v[k++] = x->x;
      v[k++] = x->y;
      v[k++] = x->z;
    }
    v[k++] = r.radius;
    v[k++] = r.reach;
    v[k++] = r.visibility;
    put(v.data(), sizeof(v));
    const int32_t created = r.frame;
    put(&created, 4);
  }
  const std::string temporary = TemporaryPathFor(path);
  {
    std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out.flush()) {
      std::remove(temporary.c_str());
      return absl::UnavailableError(absl::StrCat("cannot write ", temporary));
    }
  }
  return CommitTemporary(temporary, path);
}

absl::StatusOr<IrradianceRecords> IrradianceRecords::Read(const std::string& path,
                                                          const std::string& scene_hash,
                                                          int frame,
                                                          float cell) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  }
  const std::string bytes((std::istreambuf_iterator<char>(in)), {});
  auto bad = [&](const std::string& why) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": not an irradiance cache (", why, ")"));
  };
  size_t at = 0;
  auto take = [&](void* out, size_t size) {
    if (bytes.size() - at < size) {
      return false;
    }
    std::memcpy(out, bytes.data() + at, size);
    at += size;
    return true;
  };
  char magic[sizeof(kMagic)];
  uint32_t hash_size = 0;
  if (!take(magic, sizeof(magic)) || std::memcmp(magic, kMagic, sizeof(kMagic)) != 0 ||
      !take(&hash_size, 4) || hash_size != scene_hash.size() || bytes.size() - at < hash_size ||
      bytes.compare(at, hash_size, scene_hash) != 0) {
    return bad("header or scene hash");
  }
  at += hash_size;
  int32_t stored_frame = 0;
  uint64_t count = 0;
  if (!take(&stored_frame, 4) || stored_frame != frame || !take(&count, 8) ||
      count != (bytes.size() - at) / kRecordBytes || (bytes.size() - at) % kRecordBytes != 0) {
    return bad("frame or record count");
  }
  IrradianceRecords records(cell);
  records.records_.reserve(count);
  for (uint64_t i = 0; i < count; ++i) {
    std::array<float, kRecordFloats> v{};
    int32_t created = 0;
    take(v.data(), sizeof(v));
    take(&created, 4);
    for (const float x : v) {
      if (!std::isfinite(x)) {
        return bad(absl::StrCat("record ", i, " is not finite"));
      }
    }
    IrradianceRecord r;
    size_t k = 0;
    for (Vec3* x : {&r.p, &r.n, &r.e, &r.grad_r[0], &r.grad_r[1], &r.grad_r[2], &r.grad_t[0],
                    &r.grad_t[1], &r.grad_t[2]}) {
      *x = Vec3(v[k], v[k + 1], v[k + 2]);
      k += 3;
    }
    r.radius = v[k++];
    r.reach = v[k++];
    r.visibility = v[k++];
    r.frame = created;
    if (!(r.radius > 0) || !(r.reach > 0) || !(r.visibility >= 0) ||
        std::abs(Length(r.n) - 1) > 1e-3f || std::min({r.e.x, r.e.y, r.e.z}) < 0) {
      return bad(absl::StrCat("record ", i, " is out of range"));
    }
    records.records_.push_back(r);
    records.File(static_cast<uint32_t>(i));
  }
  return records;
}

}  // namespace rendernode::renderer
