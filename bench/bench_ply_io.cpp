// Binary PLY throughput: raw streaming read (reader only), full load into a halfedge mesh
// (read + build with repair), and write from a mesh. Reports MB/s (bytes_per_second) and
// million faces per second (Mfaces/s) on a synthetic scan of MESHPIPE_BENCH_FACES faces
// (default 10M), generated once into $TMPDIR.
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "core/memory.h"
#include "ooc/io/mesh_io.h"
#include "ooc/io/ply_io.h"
#include "tools/synth.h"

using namespace meshpipe;

namespace {

uint64_t bench_faces() {
  const char* e = std::getenv("MESHPIPE_BENCH_FACES");
  return e ? std::strtoull(e, nullptr, 10) : 10'000'000ull;
}

const std::string& input_file() {
  static std::string path = [] {
    const uint64_t n = bench_faces();
    std::string p =
        (std::filesystem::temp_directory_path() / ("meshpipe_bench_" + std::to_string(n) + ".ply"))
            .string();
    if (!std::filesystem::exists(p)) {
      SynthOptions o;
      o.faces = n;
      o.seed = 42;
      PlyWriter w(p + ".tmp");
      synthesize_scan(w, o);
      std::filesystem::rename(p + ".tmp", p);
    }
    return p;
  }();
  return path;
}

class CountSink : public MeshSink {
 public:
  void begin(const StreamHeader&) override {}
  void vertices(const VertexBatch& b) override {
    vertices_ += b.count;
    if (b.count) checksum_ += b.positions[0];
  }
  void faces(const FaceBatch& b) override {
    faces_ += b.count;
    if (b.count) checksum_ += double(b.indices[0]);
  }
  void end(const ReadStats&) override {}
  uint64_t vertices_ = 0, faces_ = 0;
  double checksum_ = 0;
};

void set_counters(benchmark::State& state, uint64_t faces, uint64_t bytes) {
  state.SetBytesProcessed(static_cast<int64_t>(bytes) * state.iterations());
  state.counters["Mfaces/s"] =
      benchmark::Counter(double(faces) * state.iterations() / 1e6, benchmark::Counter::kIsRate);
  state.counters["faces"] = double(faces);
  state.counters["peak_rss_MiB"] = double(peak_rss_bytes()) / 1048576.0;
}

void BM_PlyStreamRead(benchmark::State& state) {
  const std::string& p = input_file();
  const uint64_t bytes = std::filesystem::file_size(p);
  uint64_t faces = 0;
  for (auto _ : state) {
    CountSink s;
    read_ply(p, s);
    faces = s.faces_;
    benchmark::DoNotOptimize(s.checksum_);
  }
  set_counters(state, faces, bytes);
}

void BM_PlyLoadMesh(benchmark::State& state) {
  const std::string& p = input_file();
  const uint64_t bytes = std::filesystem::file_size(p);
  uint64_t faces = 0;
  for (auto _ : state) {
    LoadResult r = load_mesh(p);
    faces = r.mesh.n_faces();
    benchmark::DoNotOptimize(faces);
  }
  set_counters(state, faces, bytes);
}

void BM_PlyWriteMesh(benchmark::State& state) {
  const std::string& p = input_file();
  LoadResult r = load_mesh(p);
  const std::string out = p + ".out.ply";
  for (auto _ : state) save_mesh(r.mesh, out);
  set_counters(state, r.mesh.n_faces(), std::filesystem::file_size(out));
  std::filesystem::remove(out);
}

void BM_PlyStreamCopy(benchmark::State& state) {
  // Reader straight into writer (what `meshpipe convert` does for PLY -> PLY).
  const std::string& p = input_file();
  const std::string out = p + ".copy.ply";
  const uint64_t bytes = std::filesystem::file_size(p);
  uint64_t faces = 0;
  for (auto _ : state) {
    PlyWriter w(out);
    ReadStats s = read_ply(p, w);
    faces = s.faces;
  }
  set_counters(state, faces, 2 * bytes);
  std::filesystem::remove(out);
}

}  // namespace

BENCHMARK(BM_PlyStreamRead)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK(BM_PlyLoadMesh)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);
BENCHMARK(BM_PlyWriteMesh)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);
BENCHMARK(BM_PlyStreamCopy)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);

BENCHMARK_MAIN();
