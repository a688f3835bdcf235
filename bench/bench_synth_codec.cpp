// Throughput of two building blocks every import and simplification leans on: the synthetic
// scan generator (million faces per second into a sink that discards) and the chunk codec
// (encode and decode of a typical chunk of about 131k faces, float32 and float64 positions,
// with a vertex property; MB/s of raw section bytes and the compression ratio).
#include <benchmark/benchmark.h>

#include <cmath>

#include "core/mesh_builder.h"
#include "ooc/store/chunk_codec.h"
#include "tools/synth.h"

using namespace meshpipe;

namespace {

class Discard : public MeshSink {
 public:
  void begin(const StreamHeader&) override {}
  void vertices(const VertexBatch&) override {}
  void faces(const FaceBatch& b) override { faces_ += b.count; }
  void end(const ReadStats&) override {}
  uint64_t faces_ = 0;
};

void BM_Synth(benchmark::State& state) {
  SynthOptions o;
  o.faces = 4'000'000;
  o.closed = state.range(0) != 0;
  uint64_t faces = 0;
  for (auto _ : state) {
    Discard sink;
    synthesize_scan(sink, o);
    faces += sink.faces_;
  }
  state.counters["Mfaces/s"] =
      benchmark::Counter(double(faces) * 1e-6, benchmark::Counter::kIsRate);
  state.SetLabel(o.closed ? "closed" : "open");
}
BENCHMARK(BM_Synth)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond);

/// A chunk of a ~131k-face synthetic scan, positions of the given precision, a Vec3 property.
Chunk typical_chunk(Precision p) {
  Chunk c(3);
  MeshBuilder b(c.mesh);
  SynthOptions o;
  o.faces = 131072;
  o.closed = false;
  synthesize_scan(b, o);
  c.mesh.set_precision(p);
  c.global_ids.resize(c.mesh.vertices_size());
  for (uint32_t i = 0; i < c.global_ids.size(); ++i) c.global_ids[i] = i;
  auto n = c.mesh.vertex_property<Vec3>("normal");
  for (size_t i = 0; i < c.mesh.vertices_size(); ++i) n[i] = Vec3(0, std::sin(i * 1e-3), 1);
  return c;
}

void BM_ChunkEncode(benchmark::State& state) {
  const Chunk c = typical_chunk(state.range(0) ? Precision::Float64 : Precision::Float32);
  uint64_t raw = 0, file = 0;
  for (auto _ : state) {
    std::vector<uint8_t> f = encode_chunk(c, &raw);
    file = f.size();
    benchmark::DoNotOptimize(f.data());
  }
  state.SetBytesProcessed(int64_t(state.iterations() * raw));
  state.counters["ratio"] = double(raw) / double(file);
  state.SetLabel(state.range(0) ? "float64" : "float32");
}
BENCHMARK(BM_ChunkEncode)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_ChunkDecode(benchmark::State& state) {
  const Chunk c = typical_chunk(state.range(0) ? Precision::Float64 : Precision::Float32);
  uint64_t raw = 0;
  const std::vector<uint8_t> f = encode_chunk(c, &raw);
  for (auto _ : state) {
    Chunk d = decode_chunk(f, "bench.bin", 3);
    benchmark::DoNotOptimize(d.mesh.n_faces());
  }
  state.SetBytesProcessed(int64_t(state.iterations() * raw));
  state.SetLabel(state.range(0) ? "float64" : "float32");
}
BENCHMARK(BM_ChunkDecode)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
