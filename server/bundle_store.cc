#include "server/bundle_store.h"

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
    if (e.size < 0 || e.size > limits.max_unpacked_bytes - total) {
      return absl::ResourceExhaustedError(
          absl::StrCat(archive, ": unpacks to more than ", limits.max_unpacked_bytes >> 20,
                       " MiB (entry \"", name, "\" declares ", st.size, " bytes)"));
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
  std::random_device rd;
  const fs::path tmp = fs::path(dest).parent_path() / absl::StrCat(".unpack-", rd(), "-", getpid());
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
      if (entry_bytes > e.size || inflated > limits.max_unpacked_bytes) {
        status = absl::ResourceExhaustedError(
            absl::StrCat(archive, ": entry \"", e.name, "\" inflates beyond its declared size or ",
                         "the bundle beyond ", limits.max_unpacked_bytes >> 20, " MiB"));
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
    if (status.ok() && ::fsync(fd) != 0) {
      status = IoError(absl::StrCat("cannot write ", target.string()), errno);
    }
    ::close(fd);
    if (!status.ok()) {
      return fail(status);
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

absl::StatusOr<std::unique_ptr<BundleStore::Upload>> BundleStore::Begin() {
  std::error_code ec;
  fs::create_directories(root_, ec);
  if (ec) {
    return IoError(absl::StrCat("cannot create ", root_), ec.value());
  }
  std::unique_ptr<Upload> upload(new Upload(*this));
  std::string pattern = (fs::path(root_) / ".upload-XXXXXX").string();
  const int fd = mkstemp(pattern.data());
  if (fd < 0) {
    return IoError(absl::StrCat("cannot create a spool file in ", root_), errno);
  }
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
    RN_ASSIGN_OR_RETURN(info, store_.Find(id));
    info.already_present = true;
    return info;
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
  if (!fs::is_regular_file(info.scene_path, ec)) {
    return absl::NotFoundError(absl::StrCat("no bundle ", id, " on this node (upload it first)"));
  }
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
  fs::remove_all(fs::path(root_) / id, ec);
}

}  // namespace rendernode::server
