// The shade-tree compiler: located errors, folding, CSE, DCE, idempotence, golden values, and
// the backends (bytecode, native C++, GLSL through OSMesa) agreeing on random graphs.
#include "renderer/shade/shade_tree.h"

#include <cmath>
#include <filesystem>
#include <random>

#include <absl/strings/str_cat.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "renderer/shade/backends/emit.h"
#include "renderer/shade/backends/glsl.h"
#include "renderer/shade/backends/native.h"
#include "renderer/shade/backends/vm.h"

namespace rendernode::renderer {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

struct Compiled {
  absl::StatusOr<ShadeCompileResult> result;
};

absl::StatusOr<ShadeCompileResult> Compile(const json& graph, const json& blocks = json::object()) {
  static std::map<std::string, json> storage;
  storage.clear();
  ShadeBlockLibrary library;
  for (const auto& [name, b] : blocks.items()) {
    storage[name] = b;
  }
  for (const auto& [name, b] : storage) {
    library[name] = &b;
  }
  ShadeCompileOptions options;
  options.file = "scene.json";
  options.where = "materials[0].graph";
  options.blocks = &library;
  return CompileShadeGraph(graph, options);
}

ShadeProgram MustCompile(const json& graph, const json& blocks = json::object()) {
  absl::StatusOr<ShadeCompileResult> r = Compile(graph, blocks);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? r->program : ShadeProgram{};
}

ShadeOutputs RunBytecode(const ShadeProgram& p, const ShadeInputs& in) {
  ShadeOutputs out;
  ShadeBytecode(p).Eval(in, nullptr, &out);
  return out;
}

void ExpectError(const json& graph,
                 std::initializer_list<const char*> parts,
                 const json& blocks = json::object()) {
  absl::StatusOr<ShadeCompileResult> r = Compile(graph, blocks);
  ASSERT_FALSE(r.ok()) << graph.dump();
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  for (const char* part : parts) {
    EXPECT_THAT(std::string(r.status().message()), HasSubstr(part));
  }
}

int Count(const ShadeProgram& p, ShadeOp op) {
  int n = 0;
  for (const ShadeInstr& in : p.instrs) {
    n += in.op == op;
  }
  return n;
}

TEST(ShadeTreeErrors, MissingColourOutput) {
  ExpectError({{"nodes", json::array()}, {"outputs", {{"roughness", 0.5}}}},
              {"scene.json: materials[0].graph.outputs", "base_color"});
  ExpectError({{"nodes", json::array()}}, {"materials[0].graph.outputs", "required"});
}

TEST(ShadeTreeErrors, CycleIsReportedWithItsPath) {
  const json g = {{"nodes",
                   {{{"id", "a"}, {"op", "add"}, {"inputs", {{"a", "b"}, {"b", 1}}}},
                    {{"id", "b"}, {"op", "mul"}, {"inputs", {{"a", "c"}, {"b", 2}}}},
                    {{"id", "c"}, {"op", "sin"}, {"inputs", {{"x", "a"}}}}}},
                  {"outputs", {{"base_color", "a"}}}};
  ExpectError(g, {"cycle: a -> b -> c -> a", "materials[0].graph.nodes[0] (\"a\")"});
}

TEST(ShadeTreeErrors, RegionBodyReferringToItsOwnRegionIsACycle) {
  const json g = {{"nodes",
                   {{{"id", "c"}, {"op", "object_id"}},
                    {{"id", "r"},
                     {"op", "if"},
                     {"condition", "c"},
                     {"then", {{"outputs", {{"x", "r.x"}}}}},
                     {"else", {{"outputs", {{"x", 1}}}}}}}},
                  {"outputs", {{"base_color", "r.x"}}}};
  ExpectError(g, {"cycle: r -> r"});
}

TEST(ShadeTreeErrors, RecursionBetweenBlocks) {
  const json blocks = {
      {"ping",
       {{"inputs", {{"x", "float"}}},
        {"nodes", {{{"id", "p"}, {"op", "block"}, {"block", "pong"}, {"inputs", {{"x", "x"}}}}}},
        {"outputs", {{"value", "p"}}}}},
      {"pong",
       {{"inputs", {{"x", "float"}}},
        {"nodes", {{{"id", "q"}, {"op", "block"}, {"block", "ping"}, {"inputs", {{"x", "x"}}}}}},
        {"outputs", {{"value", "q"}}}}}};
  const json g = {
      {"nodes", {{{"id", "k"}, {"op", "block"}, {"block", "ping"}, {"inputs", {{"x", 1}}}}}},
      {"outputs", {{"base_color", "k"}}}};
  ExpectError(g, {"recursion: block ping -> pong -> ping"}, blocks);
}

// `depth` for loops of `count` nested in one another, each adding sin(index) to its accumulator.
json NestedLoops(int depth, int count) {
  json body = {{"nodes",
                {{{"id", "s"}, {"op", "sin"}, {"inputs", {{"x", "index"}}}},
                 {{"id", "a"}, {"op", "add"}, {"inputs", {{"a", "acc"}, {"b", "s"}}}}}},
               {"outputs", {{"acc", "a"}}}};
  for (int d = 1; d < depth; ++d) {
    body = {{"nodes",
             {{{"id", "l"},
               {"op", "for"},
               {"count", count},
               {"accumulators", {{"acc", 0}}},
               {"body", body}},
              {{"id", "a"}, {"op", "add"}, {"inputs", {{"a", "acc"}, {"b", "l.acc"}}}}}},
            {"outputs", {{"acc", "a"}}}};
  }
  return {{"nodes",
           {{{"id", "outer"},
             {"op", "for"},
             {"count", count},
             {"accumulators", {{"acc", 0}}},
             {"body", body}}}},
          {"outputs", {{"base_color", "outer.acc"}}}};
}

TEST(ShadeTreeErrors, AGraphCostingMoreThanTheBoundIsRefused) {
  // Four nested loops of 1024: ~10^12 operations per shading point, a frame that never ends.
  ExpectError(NestedLoops(4, 1024), {"materials[0].graph", "weighted operations (at most 1e+05)"});
  // Two nested loops of 64 (~20,000 operations) are fine, and the cost backend counts them.
  const ShadeProgram p = MustCompile(NestedLoops(2, 64));
  EXPECT_GT(StaticCost(p), 64.0 * 64.0);
  EXPECT_LE(StaticCost(p), kMaxShadeCost);
}

TEST(ShadeTreeErrors, BlockCallChainsAreBounded) {
  // b0 calls b1 calls ... b99: distinct blocks, no recursion, but a call chain 100 deep.
  json blocks = json::object();
  for (int i = 0; i < 100; ++i) {
    json nodes = json::array();
    std::string out = "x";
    if (i + 1 < 100) {
      nodes.push_back({{"id", "c"},
                       {"op", "block"},
                       {"block", absl::StrCat("b", i + 1)},
                       {"inputs", {{"x", "x"}}}});
      out = "c";
    }
    blocks[absl::StrCat("b", i)] = {
        {"inputs", {{"x", "float"}}}, {"nodes", nodes}, {"outputs", {{"value", out}}}};
  }
  const json g = {
      {"nodes", {{{"id", "k"}, {"op", "block"}, {"block", "b0"}, {"inputs", {{"x", 1}}}}}},
      {"outputs", {{"base_color", "k"}}}};
  ExpectError(g, {"blocks nest more than 64 calls deep"}, blocks);
}

TEST(ShadeTreeErrors, TypeMismatchesAreNotCoerced) {
  // vec2 + vec3.
  ExpectError({{"nodes",
                {{{"id", "uv"}, {"op", "uv"}},
                 {{"id", "s"}, {"op", "add"}, {"inputs", {{"a", "uv"}, {"b", {1, 2, 3}}}}}}},
               {"outputs", {{"base_color", "s"}}}},
              {"materials[0].graph.nodes[1] (\"s\").inputs.b", "type mismatch", "vec2", "vec3"});
  // A vec2 where the colour (vec3) output is.
  ExpectError({{"nodes", {{{"id", "uv"}, {"op", "uv"}}}}, {"outputs", {{"base_color", "uv"}}}},
              {"outputs.base_color", "expected vec3, got vec2"});
  // A vector where a float is required.
  ExpectError({{"nodes",
                {{{"id", "n"}, {"op", "normal"}},
                 {{"id", "c"}, {"op", "less"}, {"inputs", {{"a", "n"}, {"b", 0}}}}}},
               {"outputs", {{"base_color", 1}}}},
              {"nodes[1] (\"c\").inputs.a", "expected float, got vec3"});
  ExpectError({{"nodes",
                {{{"id", "n"}, {"op", "normal"}},
                 {{"id", "r"},
                  {"op", "if"},
                  {"condition", 1},
                  {"then", {{"outputs", {{"x", "n"}}}}},
                  {"else", {{"outputs", {{"x", 0}}}}}}}},
               {"outputs", {{"base_color", "r.x"}}}},
              {"else.outputs.x", "then gives vec3, else float"});
}

TEST(ShadeTreeErrors, LoopWithoutAConstantBound) {
  const json g = {{"nodes",
                   {{{"id", "id"}, {"op", "object_id"}},
                    {{"id", "l"},
                     {"op", "for"},
                     {"count", "id"},
                     {"accumulators", {{"s", 0}}},
                     {"body", {{"outputs", {{"s", "s"}}}}}}}},
                  {"outputs", {{"base_color", "l.s"}}}};
  ExpectError(g, {"nodes[1] (\"l\").count", "unbounded loop"});
  json big = g;
  big["nodes"][1]["count"] = 5000;
  ExpectError(big, {"count", "expected an integer in [0, 1024], got 5000"});
}

TEST(ShadeTreeErrors, UnknownOpsFieldsAndReferences) {
  ExpectError({{"nodes", {{{"id", "x"}, {"op", "blend"}}}}, {"outputs", {{"base_color", "x"}}}},
              {"nodes[0] (\"x\").op", "unknown op \"blend\"", "mix"});
  ExpectError({{"nodes", {{{"id", "x"}, {"op", "sin"}, {"inputs", {{"y", 1}}}}}},
               {"outputs", {{"base_color", "x"}}}},
              {"nodes[0] (\"x\").inputs.y", "unknown input"});
  ExpectError({{"nodes", {{{"id", "x"}, {"op", "sin"}, {"inputs", {{"x", "nope"}}}}}},
               {"outputs", {{"base_color", "x"}}}},
              {"inputs.x", "no node \"nope\""});
  ExpectError({{"nodes", {{{"id", "x"}, {"op", "sin"}, {"inputs", {{"x", "uv"}}}}}},
               {"outputs", {{"base_color", "x"}}}},
              {"no node \"uv\"", "\"op\": \"uv\""});
  ExpectError({{"nodes", {{{"id", "x"}, {"op", "uv"}}, {{"id", "x"}, {"op", "uv"}}}},
               {"outputs", {{"base_color", 1}}}},
              {"nodes[1].id", "duplicate id"});
  ExpectError({{"nodes", json::array()}, {"outputs", {{"colour", 1}}}},
              {"outputs.colour", "unknown output"});
  ExpectError({{"nodes", {{{"id", "b"}, {"op", "block"}, {"block", "missing"}}}},
               {"outputs", {{"base_color", "b"}}}},
              {"nodes[0] (\"b\").block", "no shader block named \"missing\""});
}

TEST(ShadeTreeErrors, UncalledBlocksAreCheckedToo) {
  const json blocks = {
      {"bad",
       {{"inputs", {{"x", "vec2"}}},
        {"nodes", {{{"id", "d"}, {"op", "dot"}, {"inputs", {{"a", "x"}, {"b", {1, 2, 3}}}}}}},
        {"outputs", {{"value", "d"}}}}}};
  ExpectError({{"nodes", json::array()}, {"outputs", {{"base_color", 0.5}}}},
              {"shader_blocks.bad.nodes[0] (\"d\").inputs.b", "expected vec2, got vec3"}, blocks);
}

TEST(ShadeTreePasses, ConstantsFoldAway) {
  const json g = {{"nodes",
                   {{{"id", "a"}, {"op", "mul"}, {"inputs", {{"a", 0.5}, {"b", 0.5}}}},
                    {{"id", "c"},
                     {"op", "mix"},
                     {"inputs", {{"a", {0, 0, 0}}, {"b", {1, 1, 1}}, {"t", "a"}}}}}},
                  {"outputs", {{"base_color", "c"}, {"roughness", "a"}}}};
  absl::StatusOr<ShadeCompileResult> r = Compile(g);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(Count(r->program, ShadeOp::kConstant), static_cast<int>(r->program.instrs.size()));
  EXPECT_GE(r->stats.folded, 3);  // mul, splat, mix
  std::array<float, 3> c;
  ASSERT_TRUE(r->program.ConstantOutput(ShadeOutput::kBaseColor, &c));
  EXPECT_FLOAT_EQ(c[0], 0.25f);
  EXPECT_EQ(StaticCost(r->program), 0);
}

TEST(ShadeTreePasses, SharedSubexpressionsAreComputedOnce) {
  // sin(uv.x) written twice, and a + b next to b + a.
  const json g = {
      {"nodes",
       {{{"id", "uv"}, {"op", "uv"}},
        {{"id", "x"}, {"op", "component"}, {"index", 0}, {"inputs", {{"x", "uv"}}}},
        {{"id", "y"}, {"op", "component"}, {"index", 1}, {"inputs", {{"x", "uv"}}}},
        {{"id", "s1"}, {"op", "sin"}, {"inputs", {{"x", "x"}}}},
        {{"id", "s2"}, {"op", "sin"}, {"inputs", {{"x", "x"}}}},
        {{"id", "p"}, {"op", "add"}, {"inputs", {{"a", "s1"}, {"b", "y"}}}},
        {{"id", "q"}, {"op", "add"}, {"inputs", {{"a", "y"}, {"b", "s2"}}}},
        {{"id", "c"}, {"op", "vec3"}, {"inputs", {{"x", "p"}, {"y", "q"}, {"z", "s2"}}}}}},
      {"outputs", {{"base_color", "c"}}}};
  absl::StatusOr<ShadeCompileResult> r = Compile(g);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(Count(r->program, ShadeOp::kSin), 1);
  EXPECT_EQ(Count(r->program, ShadeOp::kAdd), 1);
  EXPECT_EQ(r->stats.cse_hits, 2);
  ShadeInputs in;
  in.u = 0.3f;
  in.v = 0.7f;
  const ShadeOutputs out = RunBytecode(r->program, in);
  EXPECT_FLOAT_EQ(out.base_color.x, std::sin(0.3f) + 0.7f);
  EXPECT_FLOAT_EQ(out.base_color.y, out.base_color.x);
  EXPECT_FLOAT_EQ(out.base_color.z, std::sin(0.3f));
}

TEST(ShadeTreePasses, DeadNodesAreRemoved) {
  const json g = {{"nodes",
                   {{{"id", "p"}, {"op", "position"}},
                    {{"id", "unused"}, {"op", "length"}, {"inputs", {{"x", "p"}}}},
                    {{"id", "n"}, {"op", "normal"}}}},
                  {"outputs", {{"base_color", "n"}}}};
  absl::StatusOr<ShadeCompileResult> r = Compile(g);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->program.instrs.size(), 1u);
  EXPECT_EQ(r->stats.dead_removed, 2);
  EXPECT_EQ(Count(r->program, ShadeOp::kLength), 0);
}

TEST(ShadeTreePasses, ConstantConditionKeepsOneBranch) {
  const json g = {{"nodes",
                   {{{"id", "n"}, {"op", "normal"}},
                    {{"id", "r"},
                     {"op", "if"},
                     {"condition", 1},
                     {"then",
                      {{"nodes", {{{"id", "t"}, {"op", "abs"}, {"inputs", {{"x", "n"}}}}}},
                       {"outputs", {{"c", "t"}}}}},
                     {"else", {{"outputs", {{"c", {0, 0, 0}}}}}}}}},
                  {"outputs", {{"base_color", "r.c"}}}};
  const ShadeProgram p = MustCompile(g);
  EXPECT_EQ(Count(p, ShadeOp::kIf), 0);
  EXPECT_EQ(Count(p, ShadeOp::kAbs), 1);
}

TEST(ShadeTreePasses, CostIsMonotoneInOps) {
  json g = {{"nodes",
             {{{"id", "uv"}, {"op", "uv"}},
              {{"id", "x"}, {"op", "component"}, {"index", 0}, {"inputs", {{"x", "uv"}}}}}},
            {"outputs", {{"base_color", "x"}}}};
  double last = StaticCost(MustCompile(g));
  for (const char* op : {"sin", "abs", "fract", "exp", "sqrt"}) {
    const std::string prev = g["outputs"]["base_color"];
    const std::string id = absl::StrCat(op, g["nodes"].size());
    g["nodes"].push_back({{"id", id}, {"op", op}, {"inputs", {{"x", prev}}}});
    g["outputs"]["base_color"] = id;
    const double cost = StaticCost(MustCompile(g));
    EXPECT_GT(cost, last) << op;
    last = cost;
  }
  // A texture fetch costs more than arithmetic, and a loop multiplies its body.
  const json tex = {{"nodes", {{{"id", "t"}, {"op", "texture"}, {"file", "/x.png"}}}},
                    {"outputs", {{"base_color", "t"}}}};
  EXPECT_EQ(StaticCost(MustCompile(tex)), kTextureFetchCost);
  EXPECT_EQ(TextureFetches(MustCompile(tex)), 1);
}

// Graphs with every construct, for idempotence and the backends.
std::vector<json> SampleGraphs() {
  std::vector<json> graphs;
  // A checker: floor(u * 8) + floor(v * 8), parity by fract(x / 2).
  graphs.push_back(
      {{"nodes",
        {{{"id", "uv"}, {"op", "uv"}},
         {{"id", "s"}, {"op", "mul"}, {"inputs", {{"a", "uv"}, {"b", 8}}}},
         {{"id", "f"}, {"op", "floor"}, {"inputs", {{"x", "s"}}}},
         {{"id", "sum"}, {"op", "dot"}, {"inputs", {{"a", "f"}, {"b", {1, 1}}}}},
         {{"id", "half"}, {"op", "mul"}, {"inputs", {{"a", "sum"}, {"b", 0.5}}}},
         {{"id", "parity"}, {"op", "fract"}, {"inputs", {{"x", "half"}}}},
         {{"id", "odd"}, {"op", "greater"}, {"inputs", {{"a", "parity"}, {"b", 0.25}}}},
         {{"id", "c"},
          {"op", "mix"},
          {"inputs", {{"a", {0.9, 0.9, 0.85}}, {"b", {0.1, 0.1, 0.12}}, {"t", "odd"}}}}}},
       {"outputs", {{"base_color", "c"}, {"roughness", "parity"}}}});
  // An if with a texture-free branch each side and a for accumulating a series.
  graphs.push_back(
      {{"nodes",
        {{{"id", "p"}, {"op", "position"}},
         {{"id", "n"}, {"op", "normal"}},
         {{"id", "x"}, {"op", "component"}, {"index", 0}, {"inputs", {{"x", "p"}}}},
         {{"id", "cond"}, {"op", "less"}, {"inputs", {{"a", "x"}, {"b", 0.5}}}},
         {{"id", "r"},
          {"op", "if"},
          {"condition", "cond"},
          {"then",
           {{"nodes", {{{"id", "a"}, {"op", "abs"}, {"inputs", {{"x", "n"}}}}}},
            {"outputs", {{"color", "a"}, {"rough", 0.2}}}}},
          {"else",
           {{"nodes",
             {{{"id", "c"}, {"op", "cross"}, {"inputs", {{"a", "n"}, {"b", "p"}}}},
              {{"id", "cn"}, {"op", "normalize"}, {"inputs", {{"x", "c"}}}}}},
            {"outputs", {{"color", "cn"}, {"rough", "x"}}}}}},
         {{"id", "l"},
          {"op", "for"},
          {"count", 6},
          {"accumulators", {{"sum", 0}, {"w", {1, 1, 1}}}},
          {"body",
           {{"nodes",
             {{{"id", "k"}, {"op", "mul"}, {"inputs", {{"a", "index"}, {"b", "x"}}}},
              {{"id", "sk"}, {"op", "sin"}, {"inputs", {{"x", "k"}}}},
              {{"id", "s2"}, {"op", "add"}, {"inputs", {{"a", "sum"}, {"b", "sk"}}}},
              {{"id", "w2"}, {"op", "mul"}, {"inputs", {{"a", "w"}, {"b", 0.9}}}}}},
            {"outputs", {{"sum", "s2"}, {"w", "w2"}}}}}},
         {{"id", "tint"}, {"op", "mul"}, {"inputs", {{"a", "r.color"}, {"b", "l.w"}}}},
         {{"id", "rr"}, {"op", "clamp"}, {"inputs", {{"x", "l.sum"}, {"lo", 0}, {"hi", 1}}}}}},
       {"outputs",
        {{"base_color", "tint"},
         {"roughness", "rr"},
         {"metallic", "r.rough"},
         {"emission", "l.sum"}}}});
  // Compound blocks, nested, used twice (CSE merges the two uses).
  graphs.push_back({{"nodes",
                     {{{"id", "v"}, {"op", "view"}},
                      {{"id", "n"}, {"op", "normal"}},
                      {{"id", "f1"},
                       {"op", "block"},
                       {"block", "fresnel"},
                       {"inputs", {{"n", "n"}, {"v", "v"}}}},
                      {{"id", "f2"},
                       {"op", "block"},
                       {"block", "fresnel"},
                       {"inputs", {{"n", "n"}, {"v", "v"}}}},
                      {{"id", "sum"}, {"op", "add"}, {"inputs", {{"a", "f1.value"}, {"b", "f2"}}}},
                      {{"id", "lin"}, {"op", "srgb_to_linear"}, {"inputs", {{"x", "sum"}}}},
                      {{"id", "sm"},
                       {"op", "smoothstep"},
                       {"inputs", {{"edge0", 0.1}, {"edge1", 0.9}, {"x", "sum"}}}}}},
                    {"outputs", {{"base_color", "lin"}, {"transmission", "sm"}, {"ior", 1.45}}}});
  // A loop whose accumulators swap (parallel copy) and a power.
  graphs.push_back(
      {{"nodes",
        {{{"id", "uv"}, {"op", "uv"}},
         {{"id", "a"}, {"op", "component"}, {"index", 0}, {"inputs", {{"x", "uv"}}}},
         {{"id", "b"}, {"op", "component"}, {"index", 1}, {"inputs", {{"x", "uv"}}}},
         {{"id", "l"},
          {"op", "for"},
          {"count", 3},
          {"accumulators", {{"p", "a"}, {"q", "b"}}},
          {"body", {{"outputs", {{"p", "q"}, {"q", "p"}}}}}},
         {{"id", "pw"}, {"op", "pow"}, {"inputs", {{"a", "l.p"}, {"b", 2.5}}}},
         {{"id", "c"}, {"op", "vec3"}, {"inputs", {{"x", "l.p"}, {"y", "l.q"}, {"z", "pw"}}}}}},
       {"outputs", {{"base_color", "c"}}}});
  return graphs;
}

json SampleBlocks() {
  return {{"fresnel",
           {{"inputs", {{"n", "vec3"}, {"v", "vec3"}}},
            {"nodes",
             {{{"id", "c"}, {"op", "dot"}, {"inputs", {{"a", "n"}, {"b", "v"}}}},
              {{"id", "m"}, {"op", "sub"}, {"inputs", {{"a", 1}, {"b", "c"}}}},
              {{"id", "p"}, {"op", "block"}, {"block", "pow5"}, {"inputs", {{"x", "m"}}}}}},
            {"outputs", {{"value", "p"}}}}},
          {"pow5",
           {{"inputs", {{"x", "float"}}},
            {"nodes",
             {{{"id", "x2"}, {"op", "mul"}, {"inputs", {{"a", "x"}, {"b", "x"}}}},
              {{"id", "x4"}, {"op", "mul"}, {"inputs", {{"a", "x2"}, {"b", "x2"}}}},
              {{"id", "x5"}, {"op", "mul"}, {"inputs", {{"a", "x4"}, {"b", "x"}}}}}},
            {"outputs", {{"value", "x5"}}}}}};
}

TEST(ShadeTreePasses, CompilingTheCompiledGraphChangesNothing) {
  for (const json& g : SampleGraphs()) {
    absl::StatusOr<ShadeCompileResult> first = Compile(g, SampleBlocks());
    ASSERT_TRUE(first.ok()) << first.status();
    const json again = first->program.ToGraph();
    absl::StatusOr<ShadeCompileResult> second = Compile(again);
    ASSERT_TRUE(second.ok()) << second.status() << "\n" << again.dump(1);
    EXPECT_EQ(second->program.Dump(), first->program.Dump()) << again.dump(1);
    EXPECT_EQ(second->stats.cse_hits, 0);
    // Nothing left to remove but each loop's count and unused index.
    EXPECT_LE(second->stats.dead_removed, 2 * Count(first->program, ShadeOp::kFor)) << again.dump();
  }
}

TEST(ShadeTreePasses, BlocksUsedTwiceAreComputedOnce) {
  const ShadeProgram p = MustCompile(SampleGraphs()[2], SampleBlocks());
  EXPECT_EQ(Count(p, ShadeOp::kDot), 1);
  EXPECT_EQ(Count(p, ShadeOp::kMul), 3);  // x2, x4, x5 of one pow5
}

TEST(ShadeTreeGolden, CheckerLoopAndBranchValues) {
  const std::vector<json> graphs = SampleGraphs();
  const ShadeProgram checker = MustCompile(graphs[0]);
  ShadeInputs in;
  in.u = 0.01f, in.v = 0.01f;  // cell (0, 0): even
  EXPECT_NEAR(RunBytecode(checker, in).base_color.x, 0.9f, 1e-6);
  in.u = 0.2f;  // cell (1, 0): odd
  EXPECT_NEAR(RunBytecode(checker, in).base_color.x, 0.1f, 1e-6);
  EXPECT_NEAR(RunBytecode(checker, in).roughness, 0.5f, 1e-6);

  const ShadeProgram mixed = MustCompile(graphs[1]);
  in.position = Vec3(0.25f, 2, 3);
  in.normal = Vec3(0, -1, 0);
  ShadeOutputs out = RunBytecode(mixed, in);
  float sum = 0;
  for (int k = 0; k < 6; ++k) {
    sum += std::sin(static_cast<float>(k) * 0.25f);
  }
  const float w = std::pow(0.9f, 6.0f);
  EXPECT_NEAR(out.emission.x, sum, 1e-5);
  EXPECT_NEAR(out.base_color.y, 1 * w, 1e-5);  // then: |n| * w
  EXPECT_NEAR(out.metallic, 0.2f, 1e-6);
  EXPECT_NEAR(out.roughness, std::clamp(sum, 0.0f, 1.0f), 1e-6);
  in.position = Vec3(0.75f, 0, 1);  // else: normalize(cross(n, p)) * w, rough = x
  out = RunBytecode(mixed, in);
  const Vec3 c = Normalize(Cross(in.normal, in.position)) * w;
  EXPECT_NEAR(out.base_color.x, c.x, 1e-5);
  EXPECT_NEAR(out.base_color.z, c.z, 1e-5);
  EXPECT_NEAR(out.metallic, 0.75f, 1e-6);

  const ShadeProgram swap = MustCompile(graphs[3]);
  in.u = 0.2f, in.v = 0.6f;  // three swaps: p = v, q = u
  out = RunBytecode(swap, in);
  EXPECT_FLOAT_EQ(out.base_color.x, 0.6f);
  EXPECT_FLOAT_EQ(out.base_color.y, 0.2f);
  EXPECT_NEAR(out.base_color.z, std::pow(0.6f, 2.5f), 1e-6);
}

TEST(ShadeTreeCompile, SubsurfaceDepthWarnsForThePathTracer) {
  absl::StatusOr<ShadeCompileResult> r = Compile(
      {{"nodes", json::array()}, {"outputs", {{"base_color", 0.5}, {"subsurface_depth", 2}}}});
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->warnings.size(), 1u);
  EXPECT_THAT(r->warnings[0], HasSubstr("subsurface_depth"));
  EXPECT_THAT(r->warnings[0], HasSubstr("path tracer"));
}

// --- Random graphs for differential testing --------------------------------------------------

json RandomGraph(std::mt19937& rng, int size) {
  std::vector<std::pair<std::string, ShadeType>> values;
  json nodes = json::array();
  auto add = [&](json node, ShadeType t) {
    values.emplace_back(node["id"].get<std::string>(), t);
    nodes.push_back(std::move(node));
  };
  add({{"id", "uv"}, {"op", "uv"}}, ShadeType::kVec2);
  add({{"id", "p"}, {"op", "position"}}, ShadeType::kVec3);
  add({{"id", "n"}, {"op", "normal"}}, ShadeType::kVec3);
  add({{"id", "v"}, {"op", "view"}}, ShadeType::kVec3);
  add({{"id", "o"}, {"op", "object_id"}}, ShadeType::kFloat);
  add({{"id", "tg"}, {"op", "tangent"}}, ShadeType::kVec3);
  add({{"id", "bt"}, {"op", "bitangent"}}, ShadeType::kVec3);
  std::uniform_real_distribution<float> unit(0, 1);
  auto pick = [&](ShadeType t) -> std::string {
    std::vector<std::string> c;
    for (const auto& [id, type] : values) {
      if (type == t) {
        c.push_back(id);
      }
    }
    return c[std::uniform_int_distribution<size_t>(0, c.size() - 1)(rng)];
  };
  auto any_type = [&]() {
    return static_cast<ShadeType>(std::uniform_int_distribution<int>(1, 3)(rng));
  };
  // Bounded ops keep values in a range where float results are well conditioned.
  const std::vector<std::string> binary = {"add", "sub", "mul", "min", "max"};
  const std::vector<std::string> unary = {"abs", "fract", "sin", "cos", "floor", "neg"};
  for (int i = 0; i < size; ++i) {
    const std::string id = absl::StrCat("n", i);
    const int kind = std::uniform_int_distribution<int>(0, 9)(rng);
    const ShadeType t = any_type();
    if (kind <= 2) {
      const std::string op = binary[std::uniform_int_distribution<size_t>(0, 4)(rng)];
      add({{"id", id}, {"op", op}, {"inputs", {{"a", pick(t)}, {"b", unit(rng)}}}}, t);
    } else if (kind == 3) {
      add({{"id", id},
           {"op", binary[std::uniform_int_distribution<size_t>(0, 4)(rng)]},
           {"inputs", {{"a", pick(t)}, {"b", pick(t)}}}},
          t);
    } else if (kind == 4) {
      add({{"id", id},
           {"op", unary[std::uniform_int_distribution<size_t>(0, 5)(rng)]},
           {"inputs", {{"x", pick(t)}}}},
          t);
    } else if (kind == 5) {
      add({{"id", id},
           {"op", "mix"},
           {"inputs", {{"a", pick(t)}, {"b", pick(t)}, {"t", pick(ShadeType::kFloat)}}}},
          t);
    } else if (kind == 6) {
      add({{"id", id}, {"op", "clamp"}, {"inputs", {{"x", pick(t)}, {"lo", 0}, {"hi", 1}}}}, t);
    } else if (kind == 7) {
      const ShadeType vt = unit(rng) < 0.5f ? ShadeType::kVec2 : ShadeType::kVec3;
      add({{"id", id}, {"op", "dot"}, {"inputs", {{"a", pick(vt)}, {"b", pick(vt)}}}},
          ShadeType::kFloat);
    } else if (kind == 8) {
      const std::string x = pick(ShadeType::kFloat);
      add({{"id", id},
           {"op", "if"},
           {"condition", absl::StrCat(id, "c")},
           {"then", {{"outputs", {{"r", pick(ShadeType::kVec3)}}}}},
           {"else",
            {{"nodes",
              {{{"id", "e"}, {"op", "normalize"}, {"inputs", {{"x", pick(ShadeType::kVec3)}}}}}},
             {"outputs", {{"r", "e"}}}}}},
          ShadeType::kVec3);
      // Its condition, defined after it (references may point forward).
      nodes.push_back({{"id", absl::StrCat(id, "c")},
                       {"op", "less"},
                       {"inputs", {{"a", x}, {"b", unit(rng)}}}});
      values.back().first = absl::StrCat(id, ".r");
    } else {
      add({{"id", id},
           {"op", "for"},
           {"count", std::uniform_int_distribution<int>(1, 4)(rng)},
           {"accumulators", {{"acc", pick(ShadeType::kFloat)}}},
           {"body",
            {{"nodes",
              {{{"id", "s"}, {"op", "sin"}, {"inputs", {{"x", "acc"}}}},
               {{"id", "t"},
                {"op", "mix"},
                {"inputs", {{"a", "s"}, {"b", "index"}, {"t", 0.25}}}}}},
             {"outputs", {{"acc", "t"}}}}}},
          ShadeType::kFloat);
      values.back().first = absl::StrCat(id, ".acc");
    }
  }
  return {{"nodes", nodes},
          {"outputs",
           {{"base_color", pick(ShadeType::kVec3)},
            {"roughness", pick(ShadeType::kFloat)},
            {"emission", values.back().second == ShadeType::kVec3 ? values.back().first
                                                                  : pick(ShadeType::kVec3)},
            {"normal", pick(ShadeType::kVec3)},
            {"metallic", pick(ShadeType::kFloat)}}}};
}

std::vector<ShadeInputs> RandomInputs(std::mt19937& rng, int n) {
  std::uniform_real_distribution<float> u(-1, 1);
  std::vector<ShadeInputs> points(static_cast<size_t>(n));
  for (ShadeInputs& in : points) {
    in.u = u(rng);
    in.v = u(rng);
    in.position = Vec3(u(rng), u(rng), u(rng)) * 2;
    in.normal = Normalize(Vec3(u(rng), u(rng), u(rng)));
    in.view = Normalize(Vec3(u(rng), u(rng), u(rng)));
    in.object_id = std::floor((u(rng) + 1) * 4);
    in.tangent = Normalize(Cross(in.normal, Vec3(u(rng), u(rng), u(rng))));
    in.bitangent = Cross(in.normal, in.tangent);
  }
  return points;
}

std::vector<float> Flatten(const ShadeOutputs& o) {
  return {o.base_color.x, o.base_color.y, o.base_color.z, o.roughness,       o.metallic,
          o.ior,          o.transmission, o.emission.x,   o.emission.y,      o.emission.z,
          o.normal.x,     o.normal.y,     o.normal.z,     o.subsurface_depth};
}

// |a - b| <= 1e-5 * max(1, |a|): floor and fract may flip at an exact integer, so such
// discontinuities are not counted when the two inputs are that close to one.
bool Agree(float a, float b) {
  return std::abs(a - b) <= 1e-5f * std::max(1.0f, std::abs(a));
}

std::vector<json> DifferentialGraphs() {
  std::vector<json> graphs = SampleGraphs();
  std::mt19937 rng(1234);
  for (int i = 0; i < 12; ++i) {
    graphs.push_back(RandomGraph(rng, 6 + 2 * i));
  }
  return graphs;
}

TEST(ShadeTreeBackends, NativeAgreesWithBytecode) {
  if (NativeShader::FindCompiler().empty()) {
    GTEST_SKIP() << "no C++ compiler on this machine";
  }
  const std::string cache =
      (std::filesystem::temp_directory_path() / absl::StrCat("shade-native-test-", getpid()))
          .string();
  std::mt19937 rng(99);
  const std::vector<ShadeInputs> points = RandomInputs(rng, 200);
  int g = 0;
  for (const json& graph : DifferentialGraphs()) {
    SCOPED_TRACE(absl::StrCat("graph ", g));
    const ShadeProgram p = MustCompile(graph, SampleBlocks());
    absl::StatusOr<std::unique_ptr<NativeShader>> native =
        NativeShader::Load(p, absl::StrCat("test-", g++), cache);
    ASSERT_TRUE(native.ok()) << native.status() << "\n" << EmitCpp(p, "f");
    EXPECT_TRUE((*native)->compiled_now());
    const ShadeBytecode vm(p);
    for (const ShadeInputs& in : points) {
      ShadeOutputs a, b;
      vm.Eval(in, nullptr, &a);
      (*native)->Eval(in, nullptr, &b);
      const std::vector<float> fa = Flatten(a), fb = Flatten(b);
      for (size_t k = 0; k < fa.size(); ++k) {
        ASSERT_TRUE(Agree(fa[k], fb[k]))
            << "output float " << k << ": " << fa[k] << " vs " << fb[k] << "\n"
            << p.Dump();
      }
    }
  }
  // Loading again takes the cached library.
  const ShadeProgram p = MustCompile(SampleGraphs()[0]);
  absl::StatusOr<std::unique_ptr<NativeShader>> first = NativeShader::Load(p, "test-0", cache);
  ASSERT_TRUE(first.ok());
  EXPECT_FALSE((*first)->compiled_now());
  std::filesystem::remove_all(cache);
}

TEST(ShadeTreeBackends, GlslThroughOsMesaAgreesWithBytecode) {
  absl::StatusOr<std::unique_ptr<GlslShadeRunner>> runner = GlslShadeRunner::Create(256);
  ASSERT_TRUE(runner.ok()) << runner.status();
  std::mt19937 rng(7);
  const std::vector<ShadeInputs> points = RandomInputs(rng, 256);
  int g = 0;
  int compared = 0;
  for (const json& graph : DifferentialGraphs()) {
    SCOPED_TRACE(absl::StrCat("graph ", g++));
    const ShadeProgram p = MustCompile(graph, SampleBlocks());
    absl::StatusOr<std::vector<ShadeOutputs>> gpu = (*runner)->Eval(p, points, {});
    ASSERT_TRUE(gpu.ok()) << gpu.status() << "\n" << EmitGlsl(p);
    const ShadeBytecode vm(p);
    for (size_t i = 0; i < points.size(); ++i) {
      ShadeOutputs a;
      vm.Eval(points[i], nullptr, &a);
      const std::vector<float> fa = Flatten(a), fb = Flatten((*gpu)[i]);
      for (size_t k = 0; k < fa.size(); ++k) {
        ASSERT_TRUE(Agree(fa[k], fb[k]))
            << "point " << i << " output float " << k << ": " << fa[k] << " vs " << fb[k] << "\n"
            << p.Dump();
        ++compared;
      }
    }
  }
  EXPECT_GT(compared, 10000);
}

}  // namespace
}  // namespace rendernode::renderer
