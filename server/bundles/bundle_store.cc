#include "server/bundles/bundle_store.h"

#include <fcntl.h>
#include <unistd.h>
#include <zip.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <random>
#include <set>

#include <absl/strings/str_cat.h>
#include <openssl/evp.h>
#include <sys/stat.h>

#include "common/status_macros.h"
#include "common/temp_file.h"

namespace rendernode::server {
namespace fs = std::filesystem;
namespace {

constexpr int64_t kIoChunk = 1 << 20;

absl::Status IoError(const std::string& what, int error) {
  const std::string message = absl::StrCat(what, ": ", std::strerror(error));
  return error == ENOSPC || error == EDQUOT || error == EFBIG
             ? absl::ResourceExhaustedError(absl::StrCat(message, " (disk full)"))
             : absl::InternalError(message);
}

// Owns a zip_t.
struct ZipCloser {
  void operator()(zip_t* z) const { zip_discard(z); }
};
struct ZipFileCloser {
  void operator()(zip_file_t* f) const { zip_fclose(f); }
};

absl::StatusOr<std::unique_ptr<zip_t, ZipCloser>> OpenArchive(const std::string& archive) {
  int error = 0;
  zip_t* z = zip_open(archive.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &error);
  if (z == nullptr) {
    zip_error_t e;
    zip_error_init_with_code(&e, error);
    const std::string message =
        absl::StrCat(archive, ": not a readable zip archive: ", zip_error_strerror(&e));
    zip_error_fini(&e);
    return error == ZIP_ER_NOENT ? absl::NotFoundError(message)
                                 : absl::InvalidArgumentError(message);
  }
  return std::unique_ptr<zip_t, ZipCloser>(z);
}

// Why an entry name is not a safe relative path, or empty if it is.
std::string UnsafeName(std::string_view name) {
  if (name.empty()) {
    return "empty name";
  }
  if (name.size() > 1024) {
    return "a name longer than 1024 bytes";
  }
  if (name.front() == '/') {
    return "absolute path";
  }
  if (name.find('\\') != std::string_view::npos) {
    return "backslash in name";
  }
  if (name.size() >= 2 && name[1] == ':') {
    return "drive letter";
  }
  std::string_view body = name;
  if (body.back() == '/') {
    body.remove_suffix(1);
  }
  size_t start = 0;
  while (start <= body.size()) {
    const size_t slash = std::min(body.find('/', start), body.size());
    const std::string_view part = body.substr(start, slash - start);
    if (part.empty() || part == ".") {
      return "empty or '.' path component";
    }
    if (part == "..") {
      return "'..' path component";
    }
    if (part.size() > 255) {
      return "a path component longer than 255 bytes";
    }
    start = slash + 1;
  }
  for (char c : name) {
    if (static_cast<unsigned char>(c) < 0x20) {
      return "control character in name";
    }
  }
  return "";
}

}  // namespace

// What an archive may inflate to: the node's cap, and for archives beyond a few MiB of output,
// at most max_ratio times the archive's size.
int64_t MaxInflated(const std::string& archive, const BundleLimits& limits) {
  std::error_code ec;
  const auto size = static_cast<int64_t>(fs::file_size(archive, ec));
  const int64_t by_ratio =
      ec ? limits.max_unpacked_bytes
         : std::max(BundleLimits::kRatioFreeBytes,
                    size > limits.max_unpacked_bytes / std::max<int64_t>(1, limits.max_ratio)
                        ? limits.max_unpacked_bytes
                        : size * limits.max_ratio);
  return std::min(limits.max_unpacked_bytes, by_ratio);
}

absl::StatusOr<std::vector<BundleEntry>> InspectBundle(const std::string& archive,
                                                       const BundleLimits& limits) {
  RN_ASSIGN_OR_RETURN(auto zip, OpenArchive(archive));
  const zip_int64_t count = zip_get_num_entries(zip.get(), 0);
  if (count < 0) {
    return absl::InvalidArgumentError(absl::StrCat(archive, ": cannot read the entry list"));
  }
  if (count > limits.max_files) {
    return absl::ResourceExhaustedError(
        absl::StrCat(archive, ": ", count, " entries; the limit is ", limits.max_files));
  }
  std::vector<BundleEntry> entries;
  std::set<std::string> names;
  int64_t total = 0;
  const int64_t max_inflated = MaxInflated(archive, limits);
  for (zip_int64_t i = 0; i < count; ++i) {
    zip_stat_t st;
    zip_stat_init(&st);
    if (zip_stat_index(zip.get(), static_cast<zip_uint64_t>(i), ZIP_FL_ENC_GUESS, &st) != 0 ||
        (st.valid & ZIP_STAT_NAME) == 0 || (st.valid & ZIP_STAT_SIZE) == 0) {
      return absl::InvalidArgumentError(absl::StrCat(archive, ": entry ", i, " is unreadable"));
    }
    const std::string name = st.name;
    if (const std::string why = UnsafeName(name); !why.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(archive, ": entry \"", name, "\" is refused: ", why));
    }
    zip_uint8_t opsys = 0;
    zip_uint32_t attributes = 0;
    if (zip_file_get_external_attributes(zip.get(), static_cast<zip_uint64_t>(i), 0, &opsys,
                                         &attributes) == 0 &&
        opsys == ZIP_OPSYS_UNIX) {
      const mode_t mode = attributes >> 16;
      const mode_t type = mode & S_IFMT;
      if (type != 0 && type != S_IFREG && type != S_IFDIR) {
        return absl::InvalidArgumentError(
            absl::StrCat(archive, ": entry \"", name, "\" is refused: ",
                         type == S_IFLNK ? "symbolic link" : "not a regular file or directory"));
      }
    }
    BundleEntry e;
    e.directory = name.back() == '/';
    e.name = e.directory ? name.substr(0, name.size() - 1) : name;
    e.size = static_cast<int64_t>(st.size);
    if (!names.insert(e.name).second) {
      return absl::InvalidArgumentError(
          absl::StrCat(archive, ": entry \"", name, "\" appears twice"));
    }
    if (e.size < 0 || e.size > max_inflated - total) {
      return absl::ResourceExhaustedError(absl::StrCat(archive, ": unpacks to more than ",
                                                       max_inflated >> 20, " MiB (entry \"", name,
                                                       "\" declares ", st.size, " bytes)"));
    }
    total += e.size;
    entries.push_back(std::move(e));
  }
  // A file may not also be a directory prefix of another entry ("a" and "a/b").
  for (const BundleEntry& e : entries) {
    if (!e.directory) {
      auto it = names.lower_bound(e.name + "/");
      if (it != names.end() && it->compare(0, e.name.size() + 1, e.name + "/") == 0) {
        return absl::InvalidArgumentError(
            absl::StrCat(archive, ": entry \"", e.name, "\" is both a file and a directory"));
      }
    }
  }
  return entries;
}

absl::Status ExtractBundle(const std::string& archive,
                           const std::string& dest,
                           const BundleLimits& limits) {
  RN_ASSIGN_OR_RETURN(const std::vector<BundleEntry> entries, InspectBundle(archive, limits));
  RN_ASSIGN_OR_RETURN(auto zip, OpenArchive(archive));
  std::error_code ec;
  if (fs::exists(dest, ec)) {
    return absl::AlreadyExistsError(absl::StrCat(dest, " already exists"));
  }
  const fs::path tmp = TemporaryPathFor(dest);
  fs::create_directories(tmp, ec);
  if (ec) {
    return IoError(absl::StrCat("cannot create ", tmp.string()), ec.value());
  }
  auto fail = [&](absl::Status s) {
    std::error_code ignored;
    fs::remove_all(tmp, ignored);
    return s;
  };
  int64_t inflated = 0;
  const int64_t max_inflated = MaxInflated(archive, limits);
  std::string buffer(static_cast<size_t>(kIoChunk), '\0');
  for (size_t i = 0; i < entries.size(); ++i) {
    const BundleEntry& e = entries[i];
    const fs::path target = tmp / e.name;
    if (e.directory) {
      fs::create_directories(target, ec);
      if (ec) {
        return fail(IoError(absl::StrCat("cannot create ", target.string()), ec.value()));
      }
      continue;
    }
    fs::create_directories(target.parent_path(), ec);
    if (ec) {
      return fail(
          IoError(absl::StrCat("cannot create ", target.parent_path().string()), ec.value()));
    }
    std::unique_ptr<zip_file_t, ZipFileCloser> in(
        zip_fopen_index(zip.get(), static_cast<zip_uint64_t>(i), 0));
    if (in == nullptr) {
      return fail(absl::InvalidArgumentError(absl::StrCat(
          archive, ": entry \"", e.name, "\" cannot be read: ", zip_strerror(zip.get()))));
    }
    // O_EXCL and O_NOFOLLOW: nothing in the fresh directory may be replaced or followed.
    const int fd =
        ::open(target.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
    if (fd < 0) {
      return fail(IoError(absl::StrCat("cannot create ", target.string()), errno));
    }
    int64_t entry_bytes = 0;
    absl::Status status;
    for (;;) {
      const zip_int64_t n = zip_fread(in.get(), buffer.data(), buffer.size());
      if (n < 0) {
        status = absl::InvalidArgumentError(absl::StrCat(
            archive, ": entry \"", e.name, "\" is corrupt: ", zip_file_strerror(in.get())));
        break;
      }
      if (n == 0) {
        break;
      }
      entry_bytes += n;
      inflated += n;
      if (entry_bytes > e.size || inflated > max_inflated) {
        status = absl::ResourceExhaustedError(
            absl::StrCat(archive, ": entry \"", e.name, "\" inflates beyond its declared size or ",
                         "the bundle beyond ", max_inflated >> 20, " MiB"));
        break;
      }
      for (zip_int64_t done = 0; done < n;) {
        const ssize_t w = ::write(fd, buffer.data() + done, static_cast<size_t>(n - done));
        if (w < 0 && errno == EINTR) {
          continue;
        }
        if (w < 0) {
          status = IoError(absl::StrCat("cannot write ", target.string()), errno);
          break;
        }
        done += w;
      }
      if (!status.ok()) {
        break;
      }
    }
    ::close(fd);
    if (!status.ok()) {
      return fail(status);
    }
  }
  // One sync for the whole bundle: an fsync per file made 20,000 small files take 40 s.
  {
    const int dir = ::open(tmp.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    const bool synced = dir >= 0 && ::syncfs(dir) == 0;
    const int error = errno;
    if (dir >= 0) {
      ::close(dir);
    }
    if (!synced) {
      return fail(IoError(absl::StrCat("cannot sync ", tmp.string()), error));
    }
  }
  fs::rename(tmp, dest, ec);
  if (ec) {
    // Another upload of the same archive may have won the race: that one is as good.
    if (fs::exists(dest)) {
      return fail(absl::OkStatus());
    }
    return fail(IoError(absl::StrCat("cannot move ", tmp.string(), " to ", dest), ec.value()));
  }
  return absl::OkStatus();
}

struct BundleStore::Upload::State {
  std::function<bool(const std::string&)> in_use;
  std::string spool;
  int fd = -1;
  int64_t bytes = 0;
  EVP_MD_CTX* sha = nullptr;
};

BundleStore::BundleStore(std::string root, BundleLimits limits)
    : root_(std::move(root)), limits_(limits) {}

BundleStore::Upload::Upload(BundleStore& store)
    : store_(store), state_(std::make_unique<State>()) {}

BundleStore::Upload::~Upload() {
  if (state_->fd >= 0) {
    ::close(state_->fd);
  }
  if (!state_->spool.empty()) {
    ::unlink(state_->spool.c_str());
  }
  if (state_->sha != nullptr) {
    EVP_MD_CTX_free(state_->sha);
  }
}

absl::StatusOr<std::unique_ptr<BundleStore::Upload>> BundleStore::Begin(
    std::function<bool(const std::string& id)> in_use) {
  std::error_code ec;
  fs::create_directories(root_, ec);
  if (ec) {
    return IoError(absl::StrCat("cannot create ", root_), ec.value());
  }
  std::unique_ptr<Upload> upload(new Upload(*this));
  std::string pattern = (fs::path(root_) / ".upload.tmp-XXXXXX").string();
  const int fd = mkstemp(pattern.data());
  if (fd < 0) {
    return IoError(absl::StrCat("cannot create a spool file in ", root_), errno);
  }
  upload->state_->in_use = std::move(in_use);
  upload->state_->fd = fd;
  upload->state_->spool = pattern;
  upload->state_->sha = EVP_MD_CTX_new();
  if (upload->state_->sha == nullptr ||
      EVP_DigestInit_ex(upload->state_->sha, EVP_sha256(), nullptr) != 1) {
    return absl::InternalError("cannot initialise SHA-256");
  }
  return upload;
}

absl::Status BundleStore::Upload::Append(std::string_view bytes) {
  State& s = *state_;
  if (s.fd < 0) {
    return absl::FailedPreconditionError("the upload is already finished");
  }
  if (static_cast<int64_t>(bytes.size()) > store_.limits_.max_archive_bytes - s.bytes) {
    return absl::ResourceExhaustedError(absl::StrCat("the bundle exceeds this node's limit of ",
                                                     store_.limits_.max_archive_bytes >> 20,
                                                     " MiB (limits.max_bundle_mb)"));
  }
  EVP_DigestUpdate(s.sha, bytes.data(), bytes.size());
  for (size_t done = 0; done < bytes.size();) {
    const ssize_t w = ::write(s.fd, bytes.data() + done, bytes.size() - done);
    if (w < 0 && errno == EINTR) {
      continue;
    }
    if (w < 0) {
      return IoError(absl::StrCat("cannot spool the upload to ", s.spool), errno);
    }
    done += static_cast<size_t>(w);
  }
  s.bytes += static_cast<int64_t>(bytes.size());
  return absl::OkStatus();
}

absl::StatusOr<BundleInfo> BundleStore::Upload::Finish() {
  State& s = *state_;
  if (s.fd < 0) {
    return absl::FailedPreconditionError("the upload is already finished");
  }
  if (::fsync(s.fd) != 0) {
    return IoError(absl::StrCat("cannot spool the upload to ", s.spool), errno);
  }
  ::close(s.fd);
  s.fd = -1;
  if (s.bytes == 0) {
    return absl::InvalidArgumentError("the upload is empty");
  }
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  EVP_DigestFinal_ex(s.sha, digest, &length);
  static constexpr char kHex[] = "0123456789abcdef";
  std::string id;
  for (unsigned int i = 0; i < length; ++i) {
    id += kHex[digest[i] >> 4];
    id += kHex[digest[i] & 15];
  }
  BundleInfo info;
  info.id = id;
  info.directory = (fs::path(store_.root_) / id).string();
  info.scene_path = (fs::path(info.directory) / "scene.json").string();
  info.archive_bytes = s.bytes;
  std::error_code ec;
  if (fs::is_directory(info.directory, ec)) {
    if (fs::exists(store_.MarkerPath(id), ec)) {
      RN_ASSIGN_OR_RETURN(info, store_.Find(id));
      info.already_present = true;
      return info;
    }
    // Unpacked before but never validated (the node died meanwhile): start afresh.
    store_.Remove(id);
  }
  RN_ASSIGN_OR_RETURN(const std::vector<BundleEntry> entries,
                      InspectBundle(s.spool, store_.limits_));
  bool has_scene = false;
  for (const BundleEntry& e : entries) {
    has_scene = has_scene || (!e.directory && e.name == "scene.json");
    info.files += e.directory ? 0 : 1;
  }
  if (!has_scene) {
    return absl::InvalidArgumentError(
        "the bundle has no scene.json at its top level (zip the scene's directory contents)");
  }
  int64_t unpacked = 0;
  for (const BundleEntry& e : entries) {
    unpacked += e.size;
  }
  RN_RETURN_IF_ERROR(store_.MakeRoom(unpacked, s.in_use));
  RN_RETURN_IF_ERROR(ExtractBundle(s.spool, info.directory, store_.limits_));
  return info;
}

absl::StatusOr<BundleInfo> BundleStore::Find(const std::string& id) const {
  if (id.size() != 64 || id.find_first_not_of("0123456789abcdef") != std::string::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat("bundle id must be 64 lowercase hex digits (a SHA-256), got \"", id, "\""));
  }
  BundleInfo info;
  info.id = id;
  info.directory = (fs::path(root_) / id).string();
  info.scene_path = (fs::path(info.directory) / "scene.json").string();
  std::error_code ec;
  if (!fs::is_regular_file(info.scene_path, ec) || !fs::exists(MarkerPath(id), ec)) {
    return absl::NotFoundError(absl::StrCat("no bundle ", id, " on this node (upload it first)"));
  }
  // Its use is its age for eviction.
  ::utimensat(AT_FDCWD, MarkerPath(id).c_str(), nullptr, 0);
  for (auto it = fs::recursive_directory_iterator(info.directory, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (it->is_regular_file(ec)) {
      ++info.files;
      info.archive_bytes += static_cast<int64_t>(it->file_size(ec));
    }
  }
  return info;
}

void BundleStore::Remove(const std::string& id) {
  if (id.size() != 64 || id.find_first_not_of("0123456789abcdef") != std::string::npos) {
    return;
  }
  std::error_code ec;
  fs::remove(MarkerPath(id), ec);
  fs::remove_all(fs::path(root_) / id, ec);
}

std::string BundleStore::MarkerPath(const std::string& id) const {
  return (fs::path(root_) / (id + ".validated")).string();
}

absl::Status BundleStore::MarkValidated(const std::string& id) {
  const std::string marker = MarkerPath(id);
  const int fd = ::open(marker.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0644);
  if (fd < 0 || ::fsync(fd) != 0) {
    const int error = errno;
    if (fd >= 0) {
      ::close(fd);
    }
    return IoError(absl::StrCat("cannot record bundle ", id, " as validated"), error);
  }
  ::close(fd);
  const int dir = ::open(root_.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);
    ::close(dir);
  }
  return absl::OkStatus();
}

namespace {

bool IsBundleId(const std::string& name) {
  return name.size() == 64 && name.find_first_not_of("0123456789abcdef") == std::string::npos;
}

int64_t TreeBytes(const fs::path& dir) {
  int64_t bytes = 0;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(dir, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (it->is_regular_file(ec)) {
      bytes += static_cast<int64_t>(it->file_size(ec));
    }
  }
  return bytes;
}

}  // namespace

int BundleStore::RemoveUnvalidated() {
  int removed = 0;
  std::error_code ec;
  for (auto it = fs::directory_iterator(root_, ec); !ec && it != fs::directory_iterator();
       it.increment(ec)) {
    const std::string name = it->path().filename().string();
    std::error_code marker_ec;
    if (IsBundleId(name) && !fs::exists(MarkerPath(name), marker_ec)) {
      Remove(name);
      ++removed;
    }
  }
  return removed;
}

int64_t BundleStore::StoredBytes() const {
  return TreeBytes(root_);
}

absl::Status BundleStore::MakeRoom(int64_t bytes,
                                   const std::function<bool(const std::string&)>& in_use) {
  if (limits_.max_total_bytes <= 0) {
    return absl::OkStatus();
  }
  if (bytes > limits_.max_total_bytes) {
    return absl::ResourceExhaustedError(
        absl::StrCat("the bundle unpacks to ", bytes >> 20, " MiB, more than the ",
                     limits_.max_total_bytes >> 20, " MiB all bundles may take on this node"));
  }
  struct Stored {
    fs::file_time_type used;
    std::string id;
    int64_t bytes;
  };
  std::vector<Stored> stored;
  int64_t total = 0;
  std::error_code ec;
  for (auto it = fs::directory_iterator(root_, ec); !ec && it != fs::directory_iterator();
       it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (!IsBundleId(name)) {
      continue;
    }
    std::error_code time_ec;
    const auto used = fs::last_write_time(MarkerPath(name), time_ec);
    stored.push_back({time_ec ? fs::file_time_type::min() : used, name, TreeBytes(it->path())});
    total += stored.back().bytes;
  }
  std::sort(stored.begin(), stored.end(),
            [](const Stored& a, const Stored& b) { return a.used < b.used; });
  for (const Stored& s : stored) {
    if (total + bytes <= limits_.max_total_bytes) {
      break;
    }
    if (in_use == nullptr || in_use(s.id)) {
      continue;
    }
    Remove(s.id);
    total -= s.bytes;
  }
  if (total + bytes > limits_.max_total_bytes) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "no room for the bundle: ", total >> 20, " MiB of bundles that queued jobs need, ",
        bytes >> 20, " MiB more would exceed the ", limits_.max_total_bytes >> 20, " MiB budget"));
  }
  return absl::OkStatus();
}

}  // namespace rendernode::server
