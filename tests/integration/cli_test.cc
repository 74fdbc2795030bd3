// The rendernode CLI as a user runs it, against a real daemon and in --local mode.
#include <signal.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "renderer/io/image_io.h"
#include "tests/integration/daemon_process.h"
#include "tests/test_util.h"
#include "tests/zip_writer.h"

namespace rendernode::testing {
namespace {

using ::testing::HasSubstr;

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    daemon_ = std::make_unique<DaemonProcess>(dir_.File("state"));
    ASSERT_TRUE(daemon_->Start()) << daemon_->log();
  }
  int Cli(const std::string& args, std::string* out) {
    return RunCommand(
        std::string(RENDERNODE_CLI_PATH) + " --node " + daemon_->address() + " " + args, out);
  }

  TempDir dir_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(CliTest, RendersThroughTheDaemonAndPrintsOutputsAndStatistics) {
  std::string out;
  const std::string scene = SourcePath("scenes/cornell-box/scene.json");
  ASSERT_EQ(
      Cli("render " + scene + " --spp 4 --resolution 32x24 --seed 3 --out " + dir_.File("shots"),
          &out),
      0)
      << out;
  EXPECT_THAT(out, HasSubstr("succeeded"));
  EXPECT_THAT(out, HasSubstr("Mrays/s"));
  EXPECT_THAT(out, HasSubstr("mean RGB"));
  EXPECT_TRUE(std::filesystem::exists(dir_.File("shots/cornell-box.0001.exr")));
  EXPECT_TRUE(std::filesystem::exists(dir_.File("shots/cornell-box.0001.png")));
  EXPECT_TRUE(std::filesystem::exists(dir_.File("shots/cornell-box.0001.aovs.exr")));
  std::smatch m;
  ASSERT_TRUE(std::regex_search(out, m, std::regex("submitted job ([0-9a-f]+)")));
  const std::string id = m[1].str();

  ASSERT_EQ(Cli("jobs", &out), 0);
  EXPECT_THAT(out, HasSubstr(id));
  ASSERT_EQ(Cli("job " + id, &out), 0);
  EXPECT_THAT(out, HasSubstr("32x24"));
  EXPECT_THAT(out, HasSubstr("seed 3"));
  ASSERT_EQ(Cli("--json job " + id, &out), 0);
  EXPECT_THAT(out, HasSubstr("\"state\": \"JOB_STATE_SUCCEEDED\""));
  ASSERT_EQ(Cli("watch " + id, &out), 0);
  ASSERT_EQ(Cli("logs " + id, &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("[job " + id + "] queued"));
  EXPECT_THAT(out, HasSubstr("[job " + id + "] succeeded"));
  EXPECT_EQ(out.find("listening on port"), std::string::npos);  // only this job's lines
  EXPECT_EQ(Cli("logs nosuchjob", &out), 2);
  ASSERT_EQ(Cli("fetch " + id + " --kind png --out " + dir_.File("fetched.png"), &out), 0) << out;
  {
    std::ifstream a(dir_.File("fetched.png"), std::ios::binary),
        b(dir_.File("shots/cornell-box.0001.png"), std::ios::binary);
    const std::string fetched((std::istreambuf_iterator<char>(a)), {}),
        original((std::istreambuf_iterator<char>(b)), {});
    EXPECT_FALSE(fetched.empty());
    EXPECT_EQ(fetched, original);
  }
  EXPECT_EQ(Cli("fetch " + id + " --frame 4", &out), 2);
  EXPECT_THAT(out, HasSubstr("has no frame 4"));
  ASSERT_EQ(Cli("pi " + id + " --save " + dir_.File("pi.exr"), &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("texel_bytes"));
  EXPECT_THAT(out, HasSubstr("max_depth"));
  EXPECT_TRUE(std::filesystem::exists(dir_.File("pi.exr")));
  EXPECT_EQ(Cli("pi " + id + " --frame 9", &out), 2);
  // The rendered frame makes the scene predictable at that resolution.
  ASSERT_EQ(Cli("estimate " + scene + " --resolution 32x24 --spp 4 --split 2", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("predicted"));
  EXPECT_THAT(out, HasSubstr("region 1: --region"));
  EXPECT_THAT(out, HasSubstr("performance image of job"));
  // At a resolution never rendered, a probe render answers.
  ASSERT_EQ(Cli("estimate " + scene + " --resolution 64x64", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("cold: a probe render"));
  ASSERT_EQ(Cli("constants " + scene, &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("fit"));
  ASSERT_EQ(Cli("constants --set t_t=1e-6 --set k_mat=2e-9", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("manager"));
  EXPECT_EQ(Cli("constants --set speed=3", &out), 2);
  ASSERT_EQ(Cli("status", &out), 0);
  EXPECT_THAT(out, HasSubstr("cores"));
  // Cancelling a finished job is refused by the node: a usage error.
  EXPECT_EQ(Cli("cancel " + id, &out), 2);
  EXPECT_THAT(out, HasSubstr("already ended"));
}

TEST_F(CliTest, RegionsOfAnEqualCostSplitMergeIntoTheWholeFrame) {
  std::string out;
  const std::string scene = SourcePath("scenes/cornell-box/scene.json");
  const std::string common = " --spp 4 --resolution 40x30 --seed 5 ";
  ASSERT_EQ(Cli("render " + scene + common + "--out " + dir_.File("whole"), &out), 0) << out;
  ASSERT_EQ(Cli("estimate " + scene + " --resolution 40x30 --spp 4 --split 3", &out), 0) << out;
  std::vector<std::string> regions;
  const std::regex region_re("--region (\\d+,\\d+,\\d+,\\d+)");
  for (auto it = std::sregex_iterator(out.begin(), out.end(), region_re);
       it != std::sregex_iterator(); ++it) {
    regions.push_back((*it)[1].str());
  }
  ASSERT_EQ(regions.size(), 3u) << out;
  std::string beauty, aovs, pis;
  for (size_t i = 0; i < regions.size(); ++i) {
    const std::string dir = dir_.File("part" + std::to_string(i));
    ASSERT_EQ(Cli("render " + scene + common + "--region " + regions[i] + " --out " + dir, &out), 0)
        << out;
    beauty += " " + dir + "/cornell-box.0001.exr";
    aovs += " " + dir + "/cornell-box.0001.aovs.exr";
    pis += " " + dir + "/cornell-box.0001.pi.exr";
  }
  ASSERT_EQ(Cli("merge " + dir_.File("merged.exr") + beauty, &out), 0) << out;
  // Each region's time from the performance image beside it, and how balanced the split was.
  EXPECT_THAT(out, HasSubstr("merged 3 regions"));
  EXPECT_THAT(out, HasSubstr("render-thread s"));
  EXPECT_THAT(out, HasSubstr("balance: the slowest region took"));
  ASSERT_EQ(Cli("merge " + dir_.File("merged.aovs.exr") + aovs, &out), 0) << out;
  ASSERT_EQ(Cli("merge " + dir_.File("merged.pi.exr") + pis, &out), 0) << out;
  // A pixel's samples depend on the pixel, not on the tiles: the merged frame is the frame.
  for (const auto& [merged, whole] :
       {std::pair<std::string, std::string>{"merged.exr", "whole/cornell-box.0001.exr"},
        {"merged.aovs.exr", "whole/cornell-box.0001.aovs.exr"}}) {
    absl::StatusOr<renderer::DecodedImage> a = renderer::ReadImage(dir_.File(merged));
    absl::StatusOr<renderer::DecodedImage> b = renderer::ReadImage(dir_.File(whole));
    ASSERT_TRUE(a.ok() && b.ok()) << merged;
    EXPECT_EQ(a->channel_names, b->channel_names);
    EXPECT_EQ(a->pixels, b->pixels) << merged;
  }
  absl::StatusOr<renderer::DecodedImage> pi = renderer::ReadImage(dir_.File("merged.pi.exr"));
  ASSERT_TRUE(pi.ok());
  const size_t stride = pi->channel_names.size();
  for (size_t i = 0; i < pi->pixels.size() / stride; ++i) {
    ASSERT_GT(pi->pixels[i * stride + 2], 0) << "pixel " << i << " has no samples";  // samples
  }

  // Refused, changing nothing: an overlap, a gap, a file of another kind or size.
  const std::string first = dir_.File("part0/cornell-box.0001.exr");
  const std::string second = dir_.File("part1/cornell-box.0001.exr");
  EXPECT_EQ(Cli("merge " + dir_.File("bad.exr") + " " + first + " " + first, &out), 2);
  EXPECT_THAT(out, HasSubstr("overlap"));
  EXPECT_EQ(Cli("merge " + dir_.File("bad.exr") + " " + first + " " + second, &out), 2);
  EXPECT_THAT(out, HasSubstr("uncovered"));
  EXPECT_EQ(Cli("merge " + dir_.File("bad.exr") + " " + first + aovs, &out), 2);
  EXPECT_THAT(out, HasSubstr("channels"));
  ASSERT_EQ(
      Cli("render " + scene + " --spp 1 --resolution 20x20 --out " + dir_.File("small"), &out), 0);
  EXPECT_EQ(Cli("merge " + dir_.File("bad.exr") + " " + first + " " +
                    dir_.File("small/cornell-box.0001.exr") + "@0,0,20,20",
                &out),
            2);
  EXPECT_THAT(out, HasSubstr("20x20"));
  EXPECT_EQ(
      Cli("merge " + dir_.File("bad.exr") + " " + dir_.File("whole/cornell-box.0001.exr"), &out),
      2);
  EXPECT_THAT(out, HasSubstr("rendernode:region"));
  EXPECT_FALSE(std::filesystem::exists(dir_.File("bad.exr")));
}

TEST_F(CliTest, AdaptiveSamplingThroughTheDaemonIsTheLocalImage) {
  std::string out;
  const std::string scene = SourcePath("scenes/cornell-box/scene.json");
  const std::string common =
      " --spp 64 --resolution 32x32 --seed 2 --noise-threshold 0.1 --min-spp 8 ";
  // The daemon renders in checkpointed passes of 16 samples; --local in one.
  ASSERT_EQ(Cli("render " + scene + common + "--out " + dir_.File("node"), &out), 0) << out;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(out, m, std::regex("submitted job ([0-9a-f]+)")));
  const std::string id = m[1].str();
  ASSERT_EQ(RunCommand(std::string(RENDERNODE_CLI_PATH) + " render " + scene + common +
                           "--local --out " + dir_.File("local"),
                       &out),
            0)
      << out;
  EXPECT_THAT(out, HasSubstr("adaptive sampling: "));
  for (const char* file : {"cornell-box.0001.exr", "cornell-box.0001.aovs.exr"}) {
    absl::StatusOr<renderer::DecodedImage> a =
        renderer::ReadImage(dir_.File(std::string("node/") + file));
    absl::StatusOr<renderer::DecodedImage> b =
        renderer::ReadImage(dir_.File(std::string("local/") + file));
    ASSERT_TRUE(a.ok() && b.ok()) << file;
    EXPECT_EQ(a->pixels, b->pixels) << file;
  }
  // The samples channel of the PI shows pixels that stopped between 8 and 64 samples.
  absl::StatusOr<renderer::DecodedImage> pi =
      renderer::ReadImage(dir_.File("node/cornell-box.0001.pi.exr"));
  ASSERT_TRUE(pi.ok());
  const size_t stride = pi->channel_names.size();
  const auto samples = std::find(pi->channel_names.begin(), pi->channel_names.end(), "samples");
  ASSERT_NE(samples, pi->channel_names.end());
  const size_t channel = static_cast<size_t>(samples - pi->channel_names.begin());
  float fewest = 1e9f, most = 0;
  for (size_t i = 0; i < pi->pixels.size() / stride; ++i) {
    fewest = std::min(fewest, pi->pixels[i * stride + channel]);
    most = std::max(most, pi->pixels[i * stride + channel]);
  }
  EXPECT_GE(fewest, 8);
  EXPECT_LT(fewest, 64);
  EXPECT_EQ(most, 64);
  ASSERT_EQ(Cli("job " + id, &out), 0);
  EXPECT_THAT(out, HasSubstr("adaptive sampling: noise threshold 0.1, min spp 8"));

  // Refused by the CLI (out of range) and by the node (min spp above spp), rendering nothing.
  EXPECT_EQ(Cli("render " + scene + " --noise-threshold 2", &out), 2);
  EXPECT_EQ(Cli("render " + scene + " --spp 8 --noise-threshold 0.1 --min-spp 9", &out), 2);
  EXPECT_THAT(out, HasSubstr("min_spp must be in [0, samples_per_pixel = 8], got 9"));
}

TEST_F(CliTest, ExitCodesDistinguishUsageRejectionAndConnectionErrors) {
  std::string out;
  const std::string scene = SourcePath("scenes/cornell-box/scene.json");
  EXPECT_EQ(Cli("render " + scene + " --frames 5-2", &out), 2);
  EXPECT_THAT(out, HasSubstr("--frames"));
  EXPECT_EQ(Cli("render " + scene + " --resolution big", &out), 2);
  EXPECT_EQ(Cli("render " + scene + " --spp 99999999", &out), 2);
  EXPECT_EQ(Cli("frobnicate", &out), 2);
  const std::string bad = dir_.Write(
      "bad.json", R"({"camera": {"position": [0,0,1], "look_at": [0,0,0], "fov_y": 40, "bogus": 1},
      "materials": [], "objects": []})");
  EXPECT_EQ(Cli("render " + bad, &out), 2);
  EXPECT_THAT(out, HasSubstr("camera.bogus: unknown key"));
  EXPECT_EQ(RunCommand(std::string(RENDERNODE_CLI_PATH) + " --node 127.0.0.1:1 status", &out), 3);
  EXPECT_THAT(out, HasSubstr("cannot reach rendernoded"));
  EXPECT_EQ(Cli("render --help", &out), 0);
  EXPECT_THAT(out, HasSubstr("--max-depth"));
  EXPECT_THAT(out, HasSubstr("Exit codes"));
}

TEST_F(CliTest, RendersObjectsWithTheirOwnTechniques) {
  std::string out;
  const std::string scene = SourcePath("scenes/cornell-box/scene.json");
  ASSERT_EQ(Cli("render " + scene +
                    " --spp 2 --resolution 24x24 --technique tall_block=vpl --technique "
                    "floor=vpl --out " +
                    dir_.File("mixed"),
                &out),
            0)
      << out;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(out, m, std::regex("submitted job ([0-9a-f]+)")));
  ASSERT_EQ(Cli("job " + m[1].str(), &out), 0);
  EXPECT_THAT(out, HasSubstr("technique path  tall_block=vpl  floor=vpl"));
  // What each technique rendered of the frame, and its time.
  EXPECT_TRUE(std::regex_search(out, std::regex(R"(technique vpl +[1-9][0-9]* pixels)"))) << out;
  // The technique AOV says which pixels the VPLs rendered.
  absl::StatusOr<renderer::DecodedImage> aovs =
      renderer::ReadImage(dir_.File("mixed/cornell-box.0001.aovs.exr"));
  ASSERT_TRUE(aovs.ok()) << aovs.status();
  const auto& names = aovs->channel_names;
  const size_t t =
      static_cast<size_t>(std::find(names.begin(), names.end(), "technique") - names.begin());
  ASSERT_LT(t, names.size());
  int vpl_pixels = 0;
  for (size_t i = 0; i < 24 * 24; ++i) {
    vpl_pixels += aovs->pixels[i * names.size() + t] == 1;
  }
  EXPECT_GT(vpl_pixels, 24 * 24 / 8);
  EXPECT_LT(vpl_pixels, 24 * 24);

  // The bundled mixed scene: raster+irradiance_cache, path and vpl objects in one frame.
  ASSERT_EQ(Cli("render " + SourcePath("scenes/mixed/scene.json") +
                    " --spp 2 --resolution 64x36 --out " + dir_.File("mixed-scene"),
                &out),
            0)
      << out;
  absl::StatusOr<renderer::DecodedImage> mixed =
      renderer::ReadImage(dir_.File("mixed-scene/mixed.0001.aovs.exr"));
  ASSERT_TRUE(mixed.ok()) << mixed.status();
  const size_t mt = static_cast<size_t>(
      std::find(mixed->channel_names.begin(), mixed->channel_names.end(), "technique") -
      mixed->channel_names.begin());
  ASSERT_LT(mt, mixed->channel_names.size());
  std::set<float> techniques;
  for (size_t i = 0; i < 64 * 36; ++i) {
    techniques.insert(mixed->pixels[i * mixed->channel_names.size() + mt]);
  }
  EXPECT_EQ(techniques.size(), 3u);  // raster+irradiance_cache, vpl, path

  // The foggy Cornell box renders through the node (path traced).
  ASSERT_EQ(Cli("render " + SourcePath("scenes/foggy/scene.json") +
                    " --spp 2 --resolution 32x32 --out " + dir_.File("foggy"),
                &out),
            0)
      << out;
  EXPECT_TRUE(std::filesystem::exists(dir_.File("foggy/foggy.0001.exr")));
  EXPECT_EQ(Cli("render " + SourcePath("scenes/foggy/scene.json") + " --technique vpl", &out), 2);
  EXPECT_THAT(out, HasSubstr("does not render participating media"));

  // The estimate splits the prediction by technique and says what "auto" chose.
  ASSERT_EQ(Cli("estimate " + SourcePath("scenes/mixed/scene.json") +
                    " --resolution 64x36 --technique floor=auto --technique glass_ball=auto",
                &out),
            0)
      << out;
  EXPECT_THAT(out, HasSubstr("technique raster+irradiance_cache"));
  EXPECT_THAT(out, HasSubstr("technique vpl"));
  EXPECT_THAT(out, HasSubstr("auto: floor -> raster+irradiance_cache"));
  EXPECT_THAT(out, HasSubstr("measured cost of the technique"));  // the mixed frame taught it
  EXPECT_THAT(out, HasSubstr("auto: glass_ball -> path (glass"));
  // A probe (a resolution never rendered) renders the floor with the VPLs themselves: nothing
  // is scaled by learned costs, and the frame rendered later calibrates the probe.
  ASSERT_EQ(Cli("estimate " + scene + " --resolution 40x40 --technique floor=vpl", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("cold: a probe render"));
  EXPECT_THAT(out, ::testing::Not(HasSubstr("scaled by this node's measured costs")));
  ASSERT_EQ(Cli("render " + scene + " --resolution 40x40 --technique floor=vpl --out " +
                    dir_.File("probed"),
                &out),
            0)
      << out;
  ASSERT_EQ(Cli("estimate " + scene + " --resolution 48x48 --technique floor=vpl", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("calibrated x"));
  EXPECT_THAT(out, HasSubstr("by 1 rendered frame(s)"));

  // The irradiance cache keeps its records in the state directory, one file per frame.
  ASSERT_EQ(Cli("render " + scene +
                    " --spp 2 --resolution 24x24 --frames 1-2 --technique "
                    "irradiance_cache --out " +
                    dir_.File("cached"),
                &out),
            0)
      << out;
  int stored = 0;
  std::error_code ec;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(
           dir_.File("state/cache/techniques/irradiance"), ec)) {
    stored += entry.path().extension() == ".ric";
  }
  EXPECT_EQ(stored, 3);  // the Cornell box's frames 1 and 2, and the mixed scene's frame 1

  // Refused at submission, naming what is wrong; nothing is queued.
  EXPECT_EQ(Cli("render " + scene + " --technique ghost=vpl", &out), 2);
  EXPECT_THAT(out, HasSubstr("no object named \"ghost\""));
  EXPECT_EQ(Cli("render " + scene + " --technique floor=photons", &out), 2);
  EXPECT_THAT(out, HasSubstr("object \"floor\": unknown technique \"photons\""));
  EXPECT_EQ(Cli("render " + scene + " --technique =vpl", &out), 2);
  EXPECT_THAT(out, HasSubstr("--technique"));
}

TEST_F(CliTest, ACancelledJobExitsWithJobFailure) {
  std::string out;
  const std::string scene = SourcePath("scenes/cornell-box/scene.json");
  ASSERT_EQ(Cli("render " + scene + " --spp 1024 --resolution 256x256 --detach", &out), 0) << out;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(out, m, std::regex("submitted job ([0-9a-f]+)")));
  const std::string id = m[1].str();
  ASSERT_EQ(Cli("cancel " + id, &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("cancelled"));
  // Following the log of an ended job prints it and returns.
  ASSERT_EQ(Cli("logs --follow " + id, &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("[job " + id + "] cancelled"));
  EXPECT_EQ(Cli("watch " + id, &out), 1);
}

TEST_F(CliTest, UploadsABundleAndRendersItOnTheNode) {
  std::string out;
  // A directory is zipped on the fly.
  ASSERT_EQ(Cli("upload " + SourcePath("scenes/materials"), &out), 0) << out;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(out, m, std::regex("bundle ([0-9a-f]{64}): 2 files")));
  const std::string id = m[1].str();
  EXPECT_THAT(out, HasSubstr("stored"));
  ASSERT_EQ(Cli("--json upload " + SourcePath("scenes/materials"), &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("\"alreadyPresent\": true"));
  EXPECT_THAT(out, HasSubstr(id));
  ASSERT_EQ(Cli("render --bundle " + id + " --spp 1 --resolution 24x16", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("succeeded"));
  EXPECT_EQ(Cli("render --bundle " + std::string(64, 'f') + " --spp 1", &out), 2);
  EXPECT_THAT(out, HasSubstr("no bundle"));
  EXPECT_EQ(Cli("render --spp 1", &out), 2);
  EXPECT_THAT(out, HasSubstr("give a scene file or --bundle"));
  // A zip-slip archive is refused with the entry named, and the node keeps serving.
  const std::string evil = dir_.File("evil.zip");
  ASSERT_TRUE(WriteZip(evil, {{"scene.json", "{}"}, {"../../outside.txt", "gotcha"}}));
  EXPECT_EQ(Cli("upload " + evil, &out), 2) << out;
  EXPECT_THAT(out, HasSubstr("../../outside.txt"));
  EXPECT_FALSE(std::filesystem::exists(dir_.File("outside.txt")));
  EXPECT_EQ(Cli("status", &out), 0);
  // A directory holding a symlink (here one to itself, which once packed the tree forever) is
  // refused before anything is sent.
  std::filesystem::copy(SourcePath("scenes/materials"), dir_.File("linked"));
  std::filesystem::create_directory_symlink(".", dir_.File("linked/again"));
  EXPECT_EQ(Cli("upload " + dir_.File("linked"), &out), 2) << out;
  EXPECT_THAT(out, HasSubstr("is a symbolic link"));
}

TEST(CliRootsTest, ScenesOutsideTheRootsAreRefused) {
  TempDir dir;
  std::filesystem::create_directories(dir.File("projects"));
  std::filesystem::copy(SourcePath("scenes/cornell-box"), dir.File("projects/cornell-box"));
  DaemonProcess daemon(dir.File("state"), {"--root", dir.File("projects")});
  ASSERT_TRUE(daemon.Start()) << daemon.log();
  const std::string cli = std::string(RENDERNODE_CLI_PATH) + " --node " + daemon.address() + " ";
  std::string out;
  EXPECT_EQ(RunCommand(cli + "render " + SourcePath("scenes/cornell-box/scene.json") +
                           " --spp 1 --resolution 8x8",
                       &out),
            2);
  EXPECT_THAT(out, HasSubstr("outside this node's allowed roots"));
  EXPECT_EQ(RunCommand(cli + "render " + dir.File("projects/cornell-box/scene.json") +
                           " --spp 1 --resolution 8x8 --out " + dir.File("elsewhere"),
                       &out),
            2);
  EXPECT_THAT(out, HasSubstr("output_dir"));
  EXPECT_EQ(RunCommand(cli + "render " + dir.File("projects/cornell-box/scene.json") +
                           " --spp 1 --resolution 8x8",
                       &out),
            0)
      << out;
}

// Everything the dynamic loader loaded for one command, from its LD_DEBUG=libs log.
std::string LoadedLibraries(const std::string& args, const TempDir& dir, const std::string& tag) {
  const std::string log = dir.File("ld-" + tag);
  std::string out;
  EXPECT_EQ(RunCommand("LD_DEBUG=libs LD_DEBUG_OUTPUT=" + log + " " +
                           std::string(RENDERNODE_CLI_PATH) + " " + args,
                       &out),
            0)
      << out;
  std::string loaded;
  for (const auto& entry : std::filesystem::directory_iterator(dir.path())) {
    if (entry.path().filename().string().rfind("ld-" + tag + ".", 0) == 0) {
      std::ifstream in(entry.path());
      loaded.append(std::istreambuf_iterator<char>(in), {});
    }
  }
  return loaded;
}

TEST(CliLocalTest, OpenImageIOIsLoadedOnlyWhenATextureNeedsIt) {
  TempDir dir;
  const std::string common = " --local --spp 1 --resolution 16x16 --out " + dir.File("out");
  // An untextured scene: EXR and PNG outputs are written without OpenImageIO.
  const std::string plain =
      LoadedLibraries("render " + SourcePath("scenes/cornell-box/scene.json") + common, dir, "a");
  ASSERT_THAT(plain, HasSubstr("libembree3"));  // the log is there
  EXPECT_EQ(plain.find("libOpenImageIO"), std::string::npos);
  EXPECT_EQ(plain.find("librendernode_oiio"), std::string::npos);
  EXPECT_TRUE(std::filesystem::exists(dir.File("out/cornell-box.0001.png")));
  // A textured one opens the module, and through it OpenImageIO.
  const std::string textured =
      LoadedLibraries("render " + SourcePath("scenes/materials/scene.json") + common, dir, "b");
  EXPECT_THAT(textured, HasSubstr("librendernode_oiio.so"));
  EXPECT_THAT(textured, HasSubstr("libOpenImageIO"));
}

TEST(CliLocalTest, RendersInProcessWithoutADaemon) {
  TempDir dir;
  std::string out;
  const int code = RunCommand(
      std::string(RENDERNODE_CLI_PATH) + " render " + SourcePath("scenes/animated/scene.json") +
          " --local --frames 2-3 --spp 2 --resolution 40x20 --out " + dir.File("local"),
      &out);
  ASSERT_EQ(code, 0) << out;
  EXPECT_TRUE(std::filesystem::exists(dir.File("local/animated.0002.exr")));
  EXPECT_TRUE(std::filesystem::exists(dir.File("local/animated.0003.png")));
  EXPECT_THAT(out, HasSubstr("frame 3: done"));
}

}  // namespace
}  // namespace rendernode::testing
