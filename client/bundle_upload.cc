#include "client/bundle_upload.h"

#include <unistd.h>
#include <zip.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>

namespace rendernode::client {
namespace fs = std::filesystem;
namespace {

constexpr size_t kChunk = 1 << 20;

// Zips the contents of `dir` into `archive`; false (with a message on stderr) on failure.
bool ZipDirectory(const fs::path& dir, const std::string& archive) {
  int error = 0;
  zip_t* z = zip_open(archive.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &error);
  if (z == nullptr) {
    std::cerr << "error: cannot create " << archive << "\n";
    return false;
  }
  std::error_code ec;
  // Symlinks are refused, as the node refuses them in bundles: following one would pack its
  // target (a link to "." packs the tree again, forever), which the node would not see.
  for (auto it = fs::recursive_directory_iterator(dir, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (it->is_symlink(ec)) {
      std::cerr << "error: " << it->path().string()
                << " is a symbolic link; a bundle holds only regular files and directories "
                   "(copy the target in instead)\n";
      zip_discard(z);
      return false;
    }
    if (!it->is_regular_file(ec)) {
      continue;
    }
    const std::string name = it->path().lexically_relative(dir).generic_string();
    zip_source_t* src = zip_source_file(z, it->path().c_str(), 0, -1);
    if (src == nullptr || zip_file_add(z, name.c_str(), src, ZIP_FL_ENC_UTF_8) < 0) {
      std::cerr << "error: cannot add " << it->path() << " to the bundle: " << zip_strerror(z)
                << "\n";
      if (src != nullptr) {
        zip_source_free(src);
      }
      zip_discard(z);
      return false;
    }
  }
  if (ec) {
    std::cerr << "error: cannot read " << dir << ": " << ec.message() << "\n";
    zip_discard(z);
    return false;
  }
  if (zip_close(z) != 0) {
    std::cerr << "error: cannot write " << archive << ": " << zip_strerror(z) << "\n";
    zip_discard(z);
    return false;
  }
  return true;
}

}  // namespace

int UploadBundle(const std::string& path, const GlobalOptions& options) {
  std::error_code ec;
  std::string archive = path;
  std::string temporary;
  if (fs::is_directory(path, ec)) {
    if (!fs::is_regular_file(fs::path(path) / "scene.json", ec)) {
      std::cerr << "error: " << path << " has no scene.json\n";
      return kExitUsage;
    }
    temporary =
        (fs::temp_directory_path() / ("rendernode-upload-" + std::to_string(getpid()) + ".zip"))
            .string();
    if (!ZipDirectory(path, temporary)) {
      fs::remove(temporary, ec);
      return kExitUsage;
    }
    archive = temporary;
  }
  struct Cleanup {
    std::string file;
    ~Cleanup() {
      if (!file.empty()) {
        std::error_code ignored;
        fs::remove(file, ignored);
      }
    }
  } cleanup{temporary};
  std::ifstream in(archive, std::ios::binary);
  if (!in) {
    std::cerr << "error: cannot read " << archive << "\n";
    return kExitUsage;
  }
  const auto total = static_cast<int64_t>(fs::file_size(archive, ec));

  auto stub = Connect(options);
  grpc::ClientContext context;
  Authorize(&context, options);
  v1::SceneBundle bundle;
  auto writer = stub->UploadScene(&context, &bundle);
  ProgressBar bar;
  v1::SceneChunk chunk;
  std::string buffer(kChunk, '\0');
  int64_t sent = 0;
  while (in) {
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    const std::streamsize n = in.gcount();
    if (n <= 0) {
      break;
    }
    chunk.set_data(buffer.data(), static_cast<size_t>(n));
    if (!writer->Write(chunk)) {
      break;  // the node ended the call early; Finish has the reason
    }
    sent += n;
    if (!options.json) {
      bar.Update(total > 0 ? static_cast<double>(sent) / static_cast<double>(total) : 0,
                 "uploading");
    }
  }
  writer->WritesDone();
  const grpc::Status status = writer->Finish();
  if (!options.json) {
    bar.Finish();
  }
  if (!status.ok()) {
    return ReportRpcError("upload " + path, status, options);
  }
  if (options.json) {
    std::printf("%s\n", ToJson(bundle).c_str());
  } else {
    std::printf(
        "bundle %s: %d files, %.1f MiB, %s\n  render it with: rendernode render --bundle %s\n",
        bundle.bundle_id().c_str(), bundle.files(),
        static_cast<double>(bundle.archive_bytes()) / (1024.0 * 1024.0),
        bundle.already_present() ? "already on the node" : "stored", bundle.bundle_id().c_str());
  }
  return kExitOk;
}

}  // namespace rendernode::client
