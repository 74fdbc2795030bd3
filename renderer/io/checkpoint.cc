#include "renderer/io/checkpoint.h"

#include <fcntl.h>
#include <unistd.h>
#include <zlib.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include <absl/strings/str_cat.h>

#include "common/temp_file.h"

namespace rendernode::renderer {
namespace fs = std::filesystem;
namespace {

// Version 02 added the adaptive-sampling buffers; version 01 files (without them) still read.
constexpr char kMagic[8] = {'R', 'N', 'C', 'K', 'P', 'T', '0', '2'};
constexpr char kMagicV1[8] = {'R', 'N', 'C', 'K', 'P', 'T', '0', '1'};

class Writer {
 public:
  template <typename T>
  void Put(const T& value) {
    PutBytes(&value, sizeof(T));
  }
  template <typename T>
  void PutArray(const std::vector<T>& values) {
    PutBytes(values.data(), values.size() * sizeof(T));
  }
  void PutBytes(const void* data, size_t size) {
    const auto* p = static_cast<const char*>(data);
    bytes_.insert(bytes_.end(), p, p + size);
  }
  std::string& bytes() { return bytes_; }

 private:
  std::string bytes_;
};

class Reader {
 public:
  explicit Reader(std::string_view bytes) : bytes_(bytes) {}
  template <typename T>
  bool Get(T* value) {
    return GetBytes(value, sizeof(T));
  }
  template <typename T>
  bool GetArray(std::vector<T>* values, size_t count) {
    if (count > (bytes_.size() - offset_) / sizeof(T)) {
      return false;
    }
    values->resize(count);
    return GetBytes(values->data(), count * sizeof(T));
  }
  bool GetBytes(void* data, size_t size) {
    if (size > bytes_.size() - offset_) {
      return false;
    }
    std::memcpy(data, bytes_.data() + offset_, size);
    offset_ += size;
    return true;
  }
  size_t remaining() const { return bytes_.size() - offset_; }

 private:
  std::string_view bytes_;
  size_t offset_ = 0;
};

uint32_t Crc(std::string_view bytes) {
  uLong crc = crc32(0L, Z_NULL, 0);
  size_t done = 0;
  while (done < bytes.size()) {
    const auto chunk = static_cast<uInt>(std::min<size_t>(bytes.size() - done, 1u << 30));
    crc = crc32(crc, reinterpret_cast<const Bytef*>(bytes.data() + done), chunk);
    done += chunk;
  }
  return static_cast<uint32_t>(crc);
}

absl::Status WriteError(const std::string& path, int error) {
  const std::string message =
      absl::StrCat("cannot write checkpoint ", path, ": ", std::strerror(error));
  return error == ENOSPC || error == EDQUOT || error == EFBIG
             ? absl::ResourceExhaustedError(message)
             : absl::InternalError(message);
}

}  // namespace

absl::Status WriteCheckpoint(const std::string& path,
                             const std::string& key,
                             const Accumulation& state) {
  const size_t pixels = static_cast<size_t>(state.width) * static_cast<size_t>(state.height);
  const bool adaptive = !state.active.empty();
  if (state.radiance_sum.size() != pixels || state.rng_state.size() != pixels ||
      (adaptive && (state.active.size() != pixels || state.odd_sum.size() != pixels ||
                    state.pixel_samples.size() != pixels))) {
    return absl::InvalidArgumentError(
        absl::StrCat("checkpoint ", path, ": the state's buffers do not match its size"));
  }
  Writer w;
  w.PutBytes(kMagic, sizeof(kMagic));
  w.Put(static_cast<uint32_t>(key.size()));
  w.PutBytes(key.data(), key.size());
  w.Put(static_cast<int32_t>(state.width));
  w.Put(static_cast<int32_t>(state.height));
  w.Put(static_cast<int32_t>(state.frame));
  w.Put(static_cast<int32_t>(state.samples_done));
  const bool has_pi = !state.performance.empty();
  w.Put(static_cast<uint8_t>(has_pi ? 1 : 0));
  w.Put(static_cast<uint8_t>(adaptive ? 1 : 0));
  w.Put(static_cast<int64_t>(state.rays));
  w.Put(static_cast<int64_t>(state.nonfinite_samples));
  w.Put(state.render_seconds);
  w.PutArray(state.radiance_sum);
  w.PutArray(state.rng_state);
  if (adaptive) {
    w.PutArray(state.odd_sum);
    w.PutArray(state.pixel_samples);
    w.PutArray(state.active);
  }
  if (has_pi) {
    for (const auto& channel : state.performance.channels) {
      if (channel.size() != pixels) {
        return absl::InvalidArgumentError(
            absl::StrCat("checkpoint ", path, ": the performance image does not match its size"));
      }
      w.PutArray(channel);
    }
  }
  w.Put(Crc(w.bytes()));

  const fs::path target(path);
  std::error_code ec;
  fs::create_directories(target.parent_path(), ec);
  if (ec) {
    return WriteError(path, ec.value());
  }
  const std::string tmp = TemporaryPathFor(path);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    return WriteError(tmp, errno);
  }
  const std::string& bytes = w.bytes();
  size_t written = 0;
  int error = 0;
  while (written < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + written, bytes.size() - written);
    if (n < 0) {
      if (errno == EINTR) {
        continue;
      }
      error = errno;
      break;
    }
    written += static_cast<size_t>(n);
  }
  if (error == 0 && ::fsync(fd) != 0) {
    error = errno;
  }
  if (::close(fd) != 0 && error == 0) {
    error = errno;
  }
  if (error == 0 && ::rename(tmp.c_str(), path.c_str()) != 0) {
    error = errno;
  }
  if (error != 0) {
    ::unlink(tmp.c_str());
    return WriteError(path, error);
  }
  return absl::OkStatus();
}

absl::StatusOr<Accumulation> ReadCheckpoint(const std::string& path, const std::string& key) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(absl::StrCat("no checkpoint at ", path));
  }
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto corrupt = [&](const char* what) {
    return absl::DataLossError(absl::StrCat("checkpoint ", path, " is corrupt: ", what));
  };
  if (bytes.size() < sizeof(kMagic) + sizeof(uint32_t) ||
      (std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0 &&
       std::memcmp(bytes.data(), kMagicV1, sizeof(kMagicV1)) != 0)) {
    return corrupt("not a rendernode checkpoint (bad magic)");
  }
  const bool v1 = std::memcmp(bytes.data(), kMagicV1, sizeof(kMagicV1)) == 0;
  const std::string_view body(bytes.data(), bytes.size() - sizeof(uint32_t));
  uint32_t stored_crc = 0;
  std::memcpy(&stored_crc, bytes.data() + body.size(), sizeof(stored_crc));
  if (Crc(body) != stored_crc) {
    return corrupt("checksum mismatch (truncated or damaged)");
  }
  Reader r(body);
  char magic[sizeof(kMagic)];
  uint32_t key_size = 0;
  r.GetBytes(magic, sizeof(magic));
  if (!r.Get(&key_size) || key_size > r.remaining()) {
    return corrupt("bad key length");
  }
  std::string stored_key(key_size, '\0');
  r.GetBytes(stored_key.data(), key_size);
  if (stored_key != key) {
    return absl::FailedPreconditionError(
        absl::StrCat("checkpoint ", path, " belongs to '", stored_key, "', not to '", key, "'"));
  }
  Accumulation state;
  int32_t width = 0, height = 0, frame = 0, samples_done = 0;
  uint8_t has_pi = 0, adaptive = 0;
  int64_t rays = 0, nonfinite = 0;
  if (!r.Get(&width) || !r.Get(&height) || !r.Get(&frame) || !r.Get(&samples_done) ||
      !r.Get(&has_pi) || (!v1 && !r.Get(&adaptive)) || !r.Get(&rays) || !r.Get(&nonfinite) ||
      !r.Get(&state.render_seconds) || width < 1 || height < 1 || samples_done < 0) {
    return corrupt("bad header");
  }
  state.width = width;
  state.height = height;
  state.frame = frame;
  state.samples_done = samples_done;
  state.rays = rays;
  state.nonfinite_samples = nonfinite;
  const size_t pixels = static_cast<size_t>(width) * static_cast<size_t>(height);
  if (!r.GetArray(&state.radiance_sum, pixels) || !r.GetArray(&state.rng_state, pixels)) {
    return corrupt("truncated pixel data");
  }
  if (adaptive != 0) {
    if (!r.GetArray(&state.odd_sum, pixels) || !r.GetArray(&state.pixel_samples, pixels) ||
        !r.GetArray(&state.active, pixels)) {
      return corrupt("truncated adaptive-sampling data");
    }
    for (size_t i = 0; i < pixels; ++i) {
      if (state.pixel_samples[i] < 0 || state.pixel_samples[i] > samples_done ||
          state.active[i] > 1) {
        return corrupt("adaptive-sampling data out of range");
      }
    }
  }
  if (has_pi != 0) {
    state.performance.width = width;
    state.performance.height = height;
    for (auto& channel : state.performance.channels) {
      if (!r.GetArray(&channel, pixels)) {
        return corrupt("truncated performance image");
      }
    }
  }
  if (r.remaining() != 0) {
    return corrupt("trailing bytes");
  }
  return state;
}

}  // namespace rendernode::renderer
