// Checkpoint files: round trip, torn and foreign files.
#include "renderer/io/checkpoint.h"

#include <zlib.h>

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "tests/test_util.h"

namespace rendernode::renderer {
namespace {
namespace fs = std::filesystem;

Accumulation SomeState() {
  Accumulation s;
  s.width = 5;
  s.height = 3;
  s.frame = 7;
  s.samples_done = 12;
  s.rays = 123456789012;
  s.nonfinite_samples = 3;
  s.render_seconds = 4.25;
  for (int i = 0; i < 15; ++i) {
    s.radiance_sum.emplace_back(0.5f * i, 1.0f / (i + 1), -0.0f);
    s.rng_state.push_back(0x9e3779b97f4a7c15ULL * (i + 1));
  }
  s.performance.Resize(5, 3);
  s.performance[PiChannel::kRays][4] = 42;
  s.performance[PiChannel::kTime][14] = 0.125f;
  return s;
}

TEST(CheckpointTest, RoundTripsEveryField) {
  const testing::TempDir tmp;
  const fs::path dir = tmp.path();
  const std::string path = (dir / "a" / "job.7.ckpt").string();  // parent created on demand
  const Accumulation s = SomeState();
  ASSERT_TRUE(WriteCheckpoint(path, "job 7", s).ok());
  absl::StatusOr<Accumulation> back = ReadCheckpoint(path, "job 7");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->width, 5);
  EXPECT_EQ(back->height, 3);
  EXPECT_EQ(back->frame, 7);
  EXPECT_EQ(back->samples_done, 12);
  EXPECT_EQ(back->rays, 123456789012);
  EXPECT_EQ(back->nonfinite_samples, 3);
  EXPECT_EQ(back->render_seconds, 4.25);
  EXPECT_EQ(back->rng_state, s.rng_state);
  for (size_t i = 0; i < s.radiance_sum.size(); ++i) {
    EXPECT_EQ(back->radiance_sum[i].x, s.radiance_sum[i].x);
    EXPECT_EQ(back->radiance_sum[i].y, s.radiance_sum[i].y);
  }
  EXPECT_EQ(back->performance.channels, s.performance.channels);
  // No temporary file is left behind.
  int files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir / "a")) {
    ++files;
  }
  EXPECT_EQ(files, 1);
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void WriteWithCrc(const std::string& path, std::string body) {
  const uint32_t crc = static_cast<uint32_t>(
      crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(body.data()), body.size()));
  body.append(reinterpret_cast<const char*>(&crc), sizeof(crc));
  std::ofstream(path, std::ios::binary | std::ios::trunc) << body;
}

TEST(CheckpointTest, RoundTripsTheAdaptiveSamplingBuffers) {
  const testing::TempDir tmp;
  const std::string path = (tmp.path() / "a.ckpt").string();
  Accumulation s = SomeState();
  for (int i = 0; i < 15; ++i) {
    s.odd_sum.emplace_back(0.25f * i, 2.0f / (i + 1), 0.0f);
    s.pixel_samples.push_back(i % 13);
    s.active.push_back(static_cast<uint8_t>(i % 2));
  }
  ASSERT_TRUE(WriteCheckpoint(path, "k", s).ok());
  absl::StatusOr<Accumulation> back = ReadCheckpoint(path, "k");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->pixel_samples, s.pixel_samples);
  EXPECT_EQ(back->active, s.active);
  ASSERT_EQ(back->odd_sum.size(), s.odd_sum.size());
  for (size_t i = 0; i < s.odd_sum.size(); ++i) {
    EXPECT_EQ(back->odd_sum[i].x, s.odd_sum[i].x);
    EXPECT_EQ(back->odd_sum[i].y, s.odd_sum[i].y);
  }
  EXPECT_EQ(back->performance.channels, s.performance.channels);

  // A pixel claiming more samples than the frame has taken is refused, even with a valid CRC.
  std::string bytes = ReadBytes(path);
  bytes.resize(bytes.size() - sizeof(uint32_t));
  const size_t counts = bytes.find(std::string(reinterpret_cast<const char*>(&s.pixel_samples[0]),
                                               s.pixel_samples.size() * sizeof(int32_t)));
  ASSERT_NE(counts, std::string::npos);
  const int32_t too_many = 99;
  bytes.replace(counts + sizeof(int32_t), sizeof(int32_t), reinterpret_cast<const char*>(&too_many),
                sizeof(too_many));
  WriteWithCrc(path, bytes);
  const absl::Status refused = ReadCheckpoint(path, "k").status();
  EXPECT_TRUE(absl::IsDataLoss(refused)) << refused;
  EXPECT_NE(refused.message().find("out of range"), std::string::npos) << refused;

  // Inconsistent adaptive buffers are refused before anything is written.
  s.pixel_samples.pop_back();
  EXPECT_TRUE(absl::IsInvalidArgument(WriteCheckpoint(path, "k", s)));
}

TEST(CheckpointTest, ReadsTheFormerFormatWithoutAdaptiveBuffers) {
  const testing::TempDir tmp;
  const std::string path = (tmp.path() / "v1.ckpt").string();
  ASSERT_TRUE(WriteCheckpoint(path, "k", SomeState()).ok());
  // Version 01: magic ...01 and no adaptive flag after the performance-image flag.
  std::string bytes = ReadBytes(path);
  bytes.resize(bytes.size() - sizeof(uint32_t));
  bytes[7] = '1';
  const size_t flags = 8 + 4 + 1 + 4 * 4;  // magic, key length, key "k", four int32
  ASSERT_EQ(bytes[flags], 1);              // has a performance image
  ASSERT_EQ(bytes[flags + 1], 0);          // not adaptive
  bytes.erase(flags + 1, 1);
  WriteWithCrc(path, bytes);
  absl::StatusOr<Accumulation> back = ReadCheckpoint(path, "k");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->rng_state, SomeState().rng_state);
  EXPECT_TRUE(back->active.empty());
  EXPECT_EQ(back->performance.channels, SomeState().performance.channels);
}

TEST(CheckpointTest, RefusesMissingTornCorruptAndForeignFiles) {
  const testing::TempDir tmp;
  const fs::path dir = tmp.path();
  const std::string path = (dir / "c.ckpt").string();
  EXPECT_TRUE(absl::IsNotFound(ReadCheckpoint(path, "k").status()));
  ASSERT_TRUE(WriteCheckpoint(path, "k", SomeState()).ok());
  EXPECT_TRUE(absl::IsFailedPrecondition(ReadCheckpoint(path, "other").status()));

  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  auto write = [&](const std::string& content) {
    std::ofstream(path, std::ios::binary | std::ios::trunc) << content;
  };
  write(bytes.substr(0, bytes.size() / 2));  // torn
  absl::Status torn = ReadCheckpoint(path, "k").status();
  EXPECT_TRUE(absl::IsDataLoss(torn)) << torn;
  EXPECT_NE(torn.message().find(path), std::string::npos);
  std::string flipped = bytes;
  flipped[bytes.size() / 2] ^= 0x40;  // one bit of pixel data
  write(flipped);
  EXPECT_TRUE(absl::IsDataLoss(ReadCheckpoint(path, "k").status()));
  write("not a checkpoint at all");
  EXPECT_TRUE(absl::IsDataLoss(ReadCheckpoint(path, "k").status()));
  write("");
  EXPECT_TRUE(absl::IsDataLoss(ReadCheckpoint(path, "k").status()));
}

TEST(CheckpointTest, AFailedWriteKeepsThePreviousCheckpoint) {
  const testing::TempDir tmp;
  const fs::path dir = tmp.path();
  const std::string path = (dir / "k.ckpt").string();
  ASSERT_TRUE(WriteCheckpoint(path, "k", SomeState()).ok());
  Accumulation bad = SomeState();
  bad.rng_state.pop_back();  // inconsistent: refused before anything is written
  EXPECT_FALSE(WriteCheckpoint(path, "k", bad).ok());
  EXPECT_TRUE(ReadCheckpoint(path, "k").ok());
  // A full disk (here: a file size limit) is RESOURCE_EXHAUSTED and replaces nothing.
  {
    testing::ScopedFileSizeLimit limit(100);
    Accumulation next = SomeState();
    next.samples_done = 13;
    absl::Status full = WriteCheckpoint(path, "k", next);
    EXPECT_TRUE(absl::IsResourceExhausted(full)) << full;
  }
  absl::StatusOr<Accumulation> kept = ReadCheckpoint(path, "k");
  ASSERT_TRUE(kept.ok()) << kept.status();
  EXPECT_EQ(kept->samples_done, 12);
  int files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) {
    ++files;
  }
  EXPECT_EQ(files, 1);  // the partial temporary file was removed
}

}  // namespace
}  // namespace rendernode::renderer
