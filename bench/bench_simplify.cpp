// Simplification against meshoptimizer 0.18 (meshopt_simplify), on the same inputs in one run:
// the bunny and synthetic scans, at 10% and 1% of the faces. Time, throughput, faces reached
// and the Metro-style symmetric error (ops/compare) as a fraction of the bounding-box
// diagonal. MeshPipe runs in memory and as a store of chunks (the way a scan larger than RAM is
// simplified), both on every core.
//
//   bench_simplify [SIZES...]      default: bunny 1M 4M 16M; WORK (default /tmp/meshpipe-bench)
//                                  holds the synthetic inputs and stores between runs; each time
//                                  is the median of RUNS runs (default 3 up to 5M faces, else 1),
//                                  the tools taking turns run by run
//                                  A size ending in "s" (1Ms, 4Ms) is that scan with its
//                                  vertices in a random order (as some pipelines number them).
#include <meshoptimizer.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "bench/simplify_bench.h"
#include "ooc/chunked_mesh.h"
#include "ooc/import/importer.h"
#include "ooc/io/mesh_io.h"
#include "ops/compare.h"
#include "ops/simplify.h"

namespace fs = std::filesystem;
using namespace meshpipe;
using bench::median;
using bench::now;
using bench::row;

namespace {

HalfedgeMesh from_triangles(const std::vector<Vec3>& p, const std::vector<unsigned>& idx) {
  HalfedgeMesh m;
  for (const Vec3& x : p) m.add_vertex(x);
  std::vector<uint64_t> off{0}, ind(idx.begin(), idx.end());
  for (size_t i = 0; i < idx.size() / 3; ++i) off.push_back(3 * (i + 1));
  m.build_from_polygons(off.data(), ind.data(), off.size() - 1);
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> sizes;
  for (int i = 1; i < argc; ++i) sizes.push_back(argv[i]);
  if (sizes.empty()) sizes = {"bunny", "1M", "4M", "16M"};
  const std::string work = bench::work_dir();
  bench::print_header();
  for (const std::string& size : sizes) {
    const std::optional<std::string> in_file = bench::input_file(size, work);
    if (!in_file) continue;
    const std::string& file = *in_file;
    const HalfedgeMesh original = load_mesh(file).mesh;
    const ChunkedMesh orig_view = ChunkedMesh::from_mesh(original);
    const uint64_t F = original.n_faces();
    std::vector<float> pos;
    const auto& pts_src = original.positions();
    std::vector<Vec3> pts(pts_src.begin(), pts_src.end());
    for (const Vec3& p : pts) pos.insert(pos.end(), {float(p.x()), float(p.y()), float(p.z())});
    std::vector<unsigned> idx;
    for (Face f : original.faces())
      for (Vertex v : original.vertices(f)) idx.push_back(v.idx());
    // timings on a shared machine vary by 10-20%: the median of three runs up to 5M faces
    const int runs = std::getenv("RUNS") ? std::max(1, std::atoi(std::getenv("RUNS")))
                     : F <= 5000000      ? 3
                                         : 1;
    const CompareOptions co = bench::compare_options(F);
    const std::string store = work + "/simplify_" + size + ".mps";
    for (double ratio : {0.1, 0.01}) {
      const uint64_t target = uint64_t(F * ratio);
      // The tools take turns, run by run (this machine's speed drifts by 10-40% over minutes:
      // three runs of one tool and then three of the next would compare the drift).
      std::vector<unsigned> mo_out(idx.size());
      size_t mo_n = 0;
      HalfedgeMesh mem, memq;
      std::optional<ChunkedMesh> cm;
      std::vector<double> t_mo, t_mem, t_memq, t_store;
      for (int run = 0; run < runs; ++run) {
        {  // meshoptimizer 0.18, no error limit
          const double t = now();
          mo_n = meshopt_simplify(mo_out.data(), idx.data(), idx.size(), pos.data(), pts.size(), 12,
                                  3 * target, 1.0f, 0, nullptr);
          t_mo.push_back(now() - t);
        }
        {  // MeshPipe in memory (the copy of the input not timed)
          mem = original;
          SimplifyOptions o;
          o.ratio = ratio;
          const double t = now();
          simplify(mem, nullptr, o);
          t_mem.push_back(now() - t);
        }
        {  // the same with the quadric cost (the faster option)
          memq = original;
          SimplifyOptions o;
          o.ratio = ratio;
          o.cost = SimplifyCost::kQuadric;
          const double t = now();
          simplify(memq, nullptr, o);
          t_memq.push_back(now() - t);
        }
        {  // MeshPipe on a store of chunks (import not timed: it is done once per scan)
          cm.reset();
          fs::remove_all(store);
          ImportOptions io;
          io.chunk_faces = uint32_t(std::clamp<uint64_t>(F / 16, 4096, 131072));
          import_mesh(file, store, io);
          cm.emplace(ChunkedMesh::open(store, 1ull << 30));
          SimplifyOptions o;
          o.ratio = ratio;
          const double t = now();
          simplify(*cm, nullptr, o);
          t_store.push_back(now() - t);
        }
      }
      mo_out.resize(mo_n);
      {
        HalfedgeMesh m = from_triangles(pts, mo_out);
        const ChunkedMesh view = ChunkedMesh::from_mesh(m);
        row(size, F, ratio, "meshoptimizer 0.18", median(t_mo), mo_n / 3,
            compare_meshes(orig_view, view, co));
      }
      {
        const ChunkedMesh view = ChunkedMesh::from_mesh(mem);
        row(size, F, ratio, "meshpipe (memory)", median(t_mem), mem.n_faces(),
            compare_meshes(orig_view, view, co));
      }
      {
        const ChunkedMesh view = ChunkedMesh::from_mesh(memq);
        row(size, F, ratio, "meshpipe (quadric)", median(t_memq), memq.n_faces(),
            compare_meshes(orig_view, view, co));
      }
      row(size, F, ratio, "meshpipe (store)", median(t_store), cm->n_faces(),
          compare_meshes(orig_view, *cm, co));
      cm.reset();
      fs::remove_all(store);
    }
  }
  return 0;
}
