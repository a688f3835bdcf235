// meshoptimizer 0.18 (meshopt_simplify) on a mesh file, as bench_simplify runs it: the
// reference that bench/bench_simplify_large.sh measures MeshPipe's store path against on
// scans too large for bench_simplify's in-memory rows. It holds what meshoptimizer needs and
// nothing more (float positions and 32-bit indices, read in a stream), so that its peak
// memory, measured from outside, is meshoptimizer's own.
//
//   bench_meshopt_file IN OUT RATIO     prints "seconds <s> faces <n>" (meshopt_simplify alone)
#include <meshoptimizer.h>

#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <vector>

#include "bench/simplify_bench.h"
#include "ooc/io/mesh_io.h"

using namespace meshpipe;

namespace {

/// Float positions and triangle indices (polygons as fans).
class Soup : public MeshSink {
 public:
  std::vector<float> pos;
  std::vector<unsigned> idx;
  void begin(const StreamHeader& h) override {
    if (h.vertex_count) pos.reserve(3 * *h.vertex_count);
    if (h.face_count) idx.reserve(3 * *h.face_count);
  }
  void vertices(const VertexBatch& b) override {
    for (size_t i = 0; i < 3 * b.count; ++i) pos.push_back(float(b.positions[i]));
  }
  void faces(const FaceBatch& b) override {
    for (size_t f = 0; f < b.count; ++f)
      for (uint64_t k = b.offsets[f] + 1; k + 1 < b.offsets[f + 1]; ++k)
        idx.insert(idx.end(), {unsigned(b.indices[b.offsets[f]]), unsigned(b.indices[k]),
                               unsigned(b.indices[k + 1])});
  }
  void end(const ReadStats&) override {}
};

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: bench_meshopt_file IN OUT RATIO\n");
    return 2;
  }
  try {
    Soup s;
    read_stream(argv[1], s);
    const size_t nv = s.pos.size() / 3;
    const size_t target = size_t(double(s.idx.size() / 3) * std::atof(argv[3]));
    std::vector<unsigned> out(s.idx.size());
    const double t = bench::now();
    const size_t n = meshopt_simplify(out.data(), s.idx.data(), s.idx.size(), s.pos.data(), nv, 12,
                                      3 * target, 1.0f, 0, nullptr);
    const double secs = bench::now() - t;
    out.resize(n);
    std::vector<unsigned>().swap(s.idx);
    // the result, its vertices renumbered in order of use
    std::vector<unsigned> remap(nv, ~0u);
    std::vector<double> p;
    for (unsigned& v : out) {
      if (remap[v] == ~0u) {
        remap[v] = unsigned(p.size() / 3);
        p.insert(p.end(), {s.pos[3 * v], s.pos[3 * v + 1], s.pos[3 * v + 2]});
      }
      v = remap[v];
    }
    std::unique_ptr<MeshSink> w = make_writer(argv[2]);
    StreamHeader h;
    h.source = argv[2];
    h.vertex_count = p.size() / 3;
    h.face_count = n / 3;
    w->begin(h);
    VertexBatch vb;
    vb.count = p.size() / 3;
    vb.positions = p.data();
    w->vertices(vb);
    std::vector<uint64_t> off(n / 3 + 1), ind(out.begin(), out.end());
    for (size_t f = 0; f <= n / 3; ++f) off[f] = 3 * f;
    FaceBatch fb;
    fb.count = n / 3;
    fb.offsets = off.data();
    fb.indices = ind.data();
    w->faces(fb);
    ReadStats st;
    st.vertices = p.size() / 3;
    st.faces = n / 3;
    w->end(st);
    std::printf("seconds %.3f faces %zu\n", secs, n / 3);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_meshopt_file: %s\n", e.what());
    return 1;
  }
  return 0;
}
