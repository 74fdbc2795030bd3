// Scene bundles: the zip reader's refusals (zip-slip, symlinks, limits), content addressing,
// and bundles through the job manager (confinement of assets, rendering, path roots).
#include "server/bundles/bundle_store.h"

#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/status_macros.h"
#include "db/sqlite_job_store.h"
#include "renderer/io/resource_manager.h"
#include "server/jobs/job_manager.h"
#include "tests/server/job_test_util.h"
#include "tests/test_util.h"
#include "tests/zip_writer.h"

namespace rendernode::server {
namespace {
namespace fs = std::filesystem;
using ::testing::HasSubstr;
using testing::ZipEntry;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// The materials scene and its texture, as a bundle would hold them.
std::vector<ZipEntry> MaterialsBundle() {
  return {{"scene.json", ReadFile(testing::SourcePath("scenes/materials/scene.json"))},
          {"checker.png", ReadFile(testing::SourcePath("scenes/materials/checker.png"))}};
}

TEST(BundleReaderTest, RefusesEntriesThatWouldEscapeOrAreNotPlainFiles) {
  testing::TempDir dir;
  const BundleLimits limits;
  struct Case {
    std::vector<ZipEntry> entries;
    std::string fragment;
  };
  const std::vector<Case> cases = {
      {{{"../evil.txt", "x"}}, "'..' path component"},
      {{{"assets/../../evil.txt", "x"}}, "'..' path component"},
      {{{"/etc/evil", "x"}}, "absolute path"},
      {{{"assets\\evil.txt", "x"}}, "backslash"},
      {{{"C:evil.txt", "x"}}, "drive letter"},
      {{{"a//b.txt", "x"}}, "empty or '.'"},
      {{{"./a.txt", "x"}}, "empty or '.'"},
      {{{"scene.json", "{}"}, {"link", "/etc/passwd", true}}, "symbolic link"},
      {{{"a", "file"}, {"a/b", "under a file"}}, "both a file and a directory"},
  };
  for (const Case& c : cases) {
    const std::string archive = dir.File("bad.zip");
    ASSERT_TRUE(testing::WriteZip(archive, c.entries)) << c.entries[0].name;
    absl::StatusOr<std::vector<BundleEntry>> listed = InspectBundle(archive, limits);
    EXPECT_TRUE(absl::IsInvalidArgument(listed.status())) << c.fragment << ": " << listed.status();
    EXPECT_THAT(std::string(listed.status().message()), HasSubstr(c.fragment));
    EXPECT_THAT(std::string(listed.status().message()), HasSubstr(archive));
    // Extraction refuses it too and leaves nothing behind.
    EXPECT_FALSE(ExtractBundle(archive, dir.File("out"), limits).ok());
    EXPECT_FALSE(fs::exists(dir.File("out")));
    EXPECT_FALSE(fs::exists(dir.File("evil.txt")));
  }
  for (const auto& e : fs::directory_iterator(dir.path())) {
    EXPECT_EQ(e.path().filename(), "bad.zip") << "left behind: " << e.path();
  }
  std::ofstream(dir.File("not.zip")) << "PK\x03\x04 but not really";
  EXPECT_TRUE(absl::IsInvalidArgument(InspectBundle(dir.File("not.zip"), limits).status()));
  EXPECT_TRUE(absl::IsNotFound(InspectBundle(dir.File("missing.zip"), limits).status()));
}

TEST(BundleReaderTest, EnforcesSizeAndCountLimits) {
  testing::TempDir dir;
  const std::string archive = dir.File("big.zip");
  ASSERT_TRUE(testing::WriteZip(
      archive, {{"scene.json", std::string(1 << 20, ' ')}, {"b.bin", std::string(1 << 20, 'b')}}));
  BundleLimits tight;
  tight.max_unpacked_bytes =
      (1 << 20) + 100;  // the archive compresses well; inflated it does not fit
  absl::Status s = InspectBundle(archive, tight).status();
  EXPECT_TRUE(absl::IsResourceExhausted(s)) << s;
  tight = BundleLimits{};
  tight.max_files = 1;
  EXPECT_TRUE(absl::IsResourceExhausted(InspectBundle(archive, tight).status()));
  // Within the limits it extracts every byte.
  ASSERT_TRUE(ExtractBundle(archive, dir.File("out"), BundleLimits{}).ok());
  EXPECT_EQ(fs::file_size(dir.File("out/b.bin")), 1u << 20);
}

TEST(BundleStoreTest, TheStoreBudgetEvictsBundlesNoJobNeeds) {
  testing::TempDir dir;
  BundleLimits limits;
  limits.max_total_bytes = 3000;  // room for one of the bundles below
  BundleStore store(dir.File("bundles"), limits);
  std::set<std::string> needed;
  auto upload = [&](const std::string& filler) -> absl::StatusOr<BundleInfo> {
    const std::string zip = dir.File("b.zip");
    EXPECT_TRUE(testing::WriteZip(zip, {{"scene.json", "{}"}, {"data.bin", filler}}));
    auto u = store.Begin([&](const std::string& id) { return needed.contains(id); });
    if (!u.ok()) {
      return u.status();
    }
    RN_RETURN_IF_ERROR((*u)->Append(ReadFile(zip)));
    RN_ASSIGN_OR_RETURN(BundleInfo info, (*u)->Finish());
    RN_RETURN_IF_ERROR(store.MarkValidated(info.id));
    return info;
  };
  absl::StatusOr<BundleInfo> a = upload(std::string(2000, 'a'));
  ASSERT_TRUE(a.ok()) << a.status();
  absl::StatusOr<BundleInfo> b = upload(std::string(2000, 'b'));
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_TRUE(absl::IsNotFound(store.Find(a->id).status()));  // evicted for b
  EXPECT_TRUE(store.Find(b->id).ok());
  needed.insert(b->id);  // a queued job names b: it stays, and c does not fit
  absl::StatusOr<BundleInfo> c = upload(std::string(2000, 'c'));
  EXPECT_TRUE(absl::IsResourceExhausted(c.status())) << c.status();
  EXPECT_TRUE(store.Find(b->id).ok());
}

TEST(BundleStoreTest, ArchivesInflatingFarBeyondTheirSizeAreRefused) {
  testing::TempDir dir;
  // 100 MiB of zeros compress to ~100 KB: beyond 64 MiB, at most 100x the archive.
  const std::string zip = dir.File("bomb.zip");
  ASSERT_TRUE(testing::WriteZip(zip, {{"scene.json", "{}"}, {"z.bin", std::string(100 << 20, 0)}}));
  const absl::Status s = ExtractBundle(zip, dir.File("out"), BundleLimits{});
  EXPECT_TRUE(absl::IsResourceExhausted(s)) << s;
  EXPECT_FALSE(fs::exists(dir.File("out")));
  // The same bytes in a larger archive (incompressible padding) are within the ratio.
  std::string noise(2 << 20, '\0');
  uint32_t x = 12345;
  for (char& c : noise) {
    x = x * 1664525u + 1013904223u;
    c = static_cast<char>(x >> 24);
  }
  const std::string padded = dir.File("padded.zip");
  ASSERT_TRUE(testing::WriteZip(
      padded, {{"scene.json", "{}"}, {"z.bin", std::string(100 << 20, 0)}, {"noise.bin", noise}}));
  EXPECT_TRUE(ExtractBundle(padded, dir.File("out2"), BundleLimits{}).ok());
}

TEST(BundleStoreTest, StoresByContentHashAndReuploadIsIdempotent) {
  testing::TempDir dir;
  const std::string archive = dir.File("m.zip");
  ASSERT_TRUE(testing::WriteZip(archive, MaterialsBundle()));
  const std::string bytes = ReadFile(archive);
  BundleStore store(dir.File("bundles"), BundleLimits{});
  auto upload = [&](const std::string& data) -> absl::StatusOr<BundleInfo> {
    auto u = store.Begin();
    if (!u.ok()) {
      return u.status();
    }
    for (size_t at = 0; at < data.size(); at += 1000) {
      if (absl::Status s = (*u)->Append(std::string_view(data).substr(at, 1000)); !s.ok()) {
        return s;
      }
    }
    return (*u)->Finish();
  };
  absl::StatusOr<BundleInfo> first = upload(bytes);
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_EQ(first->id.size(), 64u);
  EXPECT_FALSE(first->already_present);
  EXPECT_EQ(first->files, 2);
  EXPECT_TRUE(fs::is_regular_file(first->scene_path));
  EXPECT_EQ(ReadFile(fs::path(first->directory) / "checker.png"),
            ReadFile(testing::SourcePath("scenes/materials/checker.png")));
  // Not usable until validated (the job manager validates its scene first); one whose
  // validation never finished (the node died) is swept at start-up.
  EXPECT_TRUE(absl::IsNotFound(store.Find(first->id).status()));
  EXPECT_EQ(store.RemoveUnvalidated(), 1);
  EXPECT_FALSE(fs::exists(first->directory));
  first = upload(bytes);
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_FALSE(first->already_present);
  ASSERT_TRUE(store.MarkValidated(first->id).ok());
  absl::StatusOr<BundleInfo> again = upload(bytes);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->id, first->id);
  EXPECT_TRUE(again->already_present);
  EXPECT_TRUE(store.Find(first->id).ok());
  EXPECT_TRUE(absl::IsNotFound(store.Find(std::string(64, 'a')).status()));
  EXPECT_TRUE(absl::IsInvalidArgument(store.Find("../../etc").status()));
  // Only the bundle and its validation mark are left in the store: no spool or unpack
  // directories.
  int entries = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir.File("bundles"))) {
    ++entries;
  }
  EXPECT_EQ(entries, 2);

  // An archive without scene.json, and one beyond the size limit.
  ASSERT_TRUE(testing::WriteZip(dir.File("n.zip"), {{"other.json", "{}"}}));
  EXPECT_THAT(std::string(upload(ReadFile(dir.File("n.zip"))).status().message()),
              HasSubstr("no scene.json"));
  BundleStore small(dir.File("small"), BundleLimits{1000, 4000, 10});
  auto u = small.Begin();
  ASSERT_TRUE(u.ok());
  EXPECT_TRUE(absl::IsResourceExhausted((*u)->Append(bytes)));
  EXPECT_TRUE(absl::IsInvalidArgument(upload("").status()));
}

class BundleJobTest : public ::testing::Test {
 protected:
  void SetUp() override {
    fs::create_directories(dir_.File("state"));
    store_ = *db::SqliteJobStore::Open(dir_.File("state/rendernode.db"));
    config_.state_dir = dir_.File("state");
    config_.render_threads = 2;
  }
  void Start() {
    jobs_ = std::make_unique<JobManager>(*store_, resources_, config_);
    ASSERT_TRUE(jobs_->Start().ok());
  }
  absl::StatusOr<BundleInfo> Upload(const std::vector<ZipEntry>& entries) {
    const std::string archive = dir_.File("upload.zip");
    EXPECT_TRUE(testing::WriteZip(archive, entries));
    std::string bytes = ReadFile(archive);
    bool sent = false;
    return jobs_->UploadBundle([&](std::string* chunk) -> absl::StatusOr<bool> {
      if (sent) {
        return false;
      }
      *chunk = bytes;
      sent = true;
      return true;
    });
  }
  JobSnapshot WaitForEnd(const std::string& id) { return testing::WaitForEnd(*jobs_, id); }

  testing::TempDir dir_;
  NodeConfig config_;
  std::unique_ptr<db::SqliteJobStore> store_;
  renderer::ResourceManager resources_;
  std::unique_ptr<JobManager> jobs_;
};

TEST_F(BundleJobTest, AnUploadedBundleRendersAndItsAssetsStayInside) {
  Start();
  absl::StatusOr<BundleInfo> bundle = Upload(MaterialsBundle());
  ASSERT_TRUE(bundle.ok()) << bundle.status();
  JobRequest r;
  r.bundle_id = bundle->id;
  r.width = 32;
  r.height = 18;
  r.samples_per_pixel = 2;
  auto job = jobs_->Submit(r);
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(job->job.scene_path, bundle->scene_path);
  EXPECT_EQ(WaitForEnd(job->job.id).job.state, db::JobState::kSucceeded);

  r.scene_path = "/somewhere/scene.json";
  EXPECT_TRUE(absl::IsInvalidArgument(jobs_->Submit(r).status()));
  r.scene_path.clear();
  r.bundle_id = std::string(64, '0');
  EXPECT_TRUE(absl::IsNotFound(jobs_->Submit(r).status()));

  // A scene whose texture path leads out of the bundle is refused and not kept.
  std::string scene = ReadFile(testing::SourcePath("scenes/materials/scene.json"));
  const std::string escaping = std::regex_replace(
      scene, std::regex("\"checker.png\""),
      "\"../../../" + testing::SourcePath("scenes/materials/checker.png") + "\"");
  absl::StatusOr<BundleInfo> out = Upload({{"scene.json", escaping}});
  EXPECT_TRUE(absl::IsPermissionDenied(out.status())) << out.status();
  EXPECT_THAT(std::string(out.status().message()), HasSubstr("materials[0].base_color_texture"));
  // A scene naming an asset the bundle lacks is NOT_FOUND, named by its path in the bundle.
  absl::StatusOr<BundleInfo> missing = Upload({{"scene.json", scene}});
  EXPECT_TRUE(absl::IsNotFound(missing.status())) << missing.status();
  EXPECT_THAT(std::string(missing.status().message()), HasSubstr("bundle: scene.json"));
  int bundles = 0;
  for (const auto& e : fs::directory_iterator(dir_.File("state/bundles"))) {
    bundles += e.is_directory() ? 1 : 0;
  }
  EXPECT_EQ(bundles, 1);  // only the good one
}

TEST_F(BundleJobTest, ScenesAndOutputsOutsideTheRootsArePermissionDenied) {
  fs::create_directories(dir_.File("projects"));
  fs::copy(testing::SourcePath("scenes/materials"), dir_.File("projects/materials"));
  fs::create_directory_symlink(testing::SourcePath("scenes"), dir_.File("projects/link"));
  config_.roots = {dir_.File("projects")};
  Start();
  JobRequest r;
  r.width = 16;
  r.height = 16;
  r.samples_per_pixel = 1;
  r.scene_path = dir_.File("projects/materials/scene.json");
  EXPECT_TRUE(jobs_->Submit(r).ok());
  r.output_dir = dir_.File("projects/out");
  EXPECT_TRUE(jobs_->Submit(r).ok());
  r.output_dir = dir_.File("elsewhere");
  absl::Status out = jobs_->Submit(r).status();
  EXPECT_TRUE(absl::IsPermissionDenied(out)) << out;
  EXPECT_THAT(std::string(out.message()), HasSubstr("output_dir"));
  r.output_dir.clear();
  r.scene_path = testing::SourcePath("scenes/materials/scene.json");
  EXPECT_TRUE(absl::IsPermissionDenied(jobs_->Submit(r).status()));
  // A symlink inside a root that points outside it is outside.
  r.scene_path = dir_.File("projects/link/materials/scene.json");
  absl::Status link = jobs_->Submit(r).status();
  EXPECT_TRUE(absl::IsPermissionDenied(link)) << link;
  r.scene_path = dir_.File("projects/../projects/materials/scene.json");
  EXPECT_TRUE(jobs_->Submit(r).ok());
  // The estimate and constants RPCs are confined the same way.
  r.scene_path = testing::SourcePath("scenes/materials/scene.json");
  EXPECT_TRUE(absl::IsPermissionDenied(jobs_->Estimate(r, 1, 0).status()));
  EXPECT_TRUE(absl::IsPermissionDenied(jobs_->GetCostConstants(r.scene_path).status()));
}

TEST(PathPolicyTest, ComparesWholePathComponents) {
  EXPECT_TRUE(IsWithin("/mnt/a", "/mnt/a"));
  EXPECT_TRUE(IsWithin("/mnt/a/b", "/mnt/a"));
  EXPECT_FALSE(IsWithin("/mnt/ab", "/mnt/a"));
  EXPECT_FALSE(IsWithin("/mnt", "/mnt/a"));
  EXPECT_TRUE(IsWithin("/anything", "/"));
  const PathPolicy open({}, "/state");
  EXPECT_FALSE(open.confined());
  EXPECT_TRUE(open.Check("/etc/passwd", "scene_path").ok());
}

}  // namespace
}  // namespace rendernode::server
