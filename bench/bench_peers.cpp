// The simplifiers of other libraries measured with our own ruler: CGAL 5.5's edge_collapse
// (Surface_mesh_simplification) with the Garland-Heckbert plane quadrics and with its default
// Lindstrom-Turk cost and placement, on the
// inputs of bench_simplify (the bunny and synthetic scans) at 10% and 1% of the faces. Time of
// the simplification alone (the policies or the decimater set up and run; not the conversions
// to and from each library's mesh, nor its garbage collection), faces reached and the
// Metro-style symmetric error of ops/compare (the same options as bench_simplify) as a
// fraction of the bounding-box diagonal, in bench_simplify's rows, so that the two tables can
// be read side by side. The peers run on one core (they have no parallel simplification);
// MeshPipe's rows are bench_simplify's.
//
//   bench_peers [SIZES...]         default: bunny 1M; WORK (default /tmp/meshpipe-bench) holds
//                                  the synthetic inputs (shared with bench_simplify: the same
//                                  synth_<size>.ply, made here if missing); each time is the
//                                  median of RUNS runs (default 1: each peer takes 20-30 s
//                                  a million faces), the peers taking turns run by run
//                                  A size ending in "s" (1Ms) is that scan with its vertices in
//                                  a random order. Arguments starting with "--" are ignored
//                                  (bench/run.sh gives every bench_* Google Benchmark's flags).
//
// CGAL is header-only (libcgal-dev, installed by tools/setup.sh), so it is built everywhere.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

#include "bench/simplify_bench.h"
#include "ooc/chunked_mesh.h"
#include "ooc/io/mesh_io.h"
#include "ops/compare.h"

#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/GarlandHeckbert_plane_policies.h>
#include <CGAL/Surface_mesh_simplification/edge_collapse.h>

using namespace meshpipe;
using bench::median;
using bench::now;
using bench::row;

namespace {

/// A triangle mesh as plain arrays: how the input goes to each library and how its result
/// comes back.
struct Triangles {
  std::vector<Vec3> points;
  std::vector<uint32_t> indices;  ///< three per triangle
};

/// What one peer made of one input.
struct PeerOutput {
  double seconds = 0;     ///< the simplification alone
  uint64_t rejected = 0;  ///< input triangles the library's mesh would not take
  Triangles result;       ///< only the vertices the triangles use, renumbered
};

/// A halfedge mesh of triangles (as bench_simplify's from_triangles), with the repairs the
/// build made (there should be none: each peer's output is a manifold mesh).
HalfedgeMesh from_triangles(const Triangles& t, BuildReport* report) {
  HalfedgeMesh m;
  for (const Vec3& x : t.points) m.add_vertex(x);
  std::vector<uint64_t> off{0}, ind(t.indices.begin(), t.indices.end());
  for (size_t i = 0; i < t.indices.size() / 3; ++i) off.push_back(3 * (i + 1));
  *report = m.build_from_polygons(off.data(), ind.data(), off.size() - 1);
  return m;
}

/// Renumbers a result's vertices to those its triangles use (a library may keep isolated
/// vertices; compare samples every vertex).
void drop_unused_vertices(Triangles& t) {
  std::vector<uint32_t> map(t.points.size(), UINT32_MAX);
  std::vector<Vec3> kept;
  for (uint32_t& i : t.indices) {
    if (map[i] == UINT32_MAX) {
      map[i] = uint32_t(kept.size());
      kept.push_back(t.points[i]);
    }
    i = map[i];
  }
  t.points.swap(kept);
}

namespace SMS = CGAL::Surface_mesh_simplification;
using Kernel = CGAL::Simple_cartesian<double>;
using CgalMesh = CGAL::Surface_mesh<Kernel::Point_3>;

/// Stops edge_collapse once the mesh has `target` faces or fewer. (CGAL 5.5 has no face-count
/// predicate; its Count_stop_predicate counts edges, which differ from 3/2 of the faces by
/// the boundary edges.)
class FaceCountStop {
 public:
  explicit FaceCountStop(size_t target) : target_(target) {}
  template <typename Cost, typename Profile>
  bool operator()(const Cost&, const Profile& profile, std::size_t, std::size_t) const {
    // not CGAL::num_faces(), which on a Surface_mesh counts the removed faces too
    return profile.surface_mesh().number_of_faces() <= target_;
  }

 private:
  size_t target_;
};

CgalMesh to_cgal(const Triangles& in, uint64_t* rejected) {
  CgalMesh m;
  m.reserve(CgalMesh::size_type(in.points.size()), CgalMesh::size_type(in.indices.size() / 2),
            CgalMesh::size_type(in.indices.size() / 3));
  std::vector<CgalMesh::Vertex_index> v;
  v.reserve(in.points.size());
  for (const Vec3& p : in.points) v.push_back(m.add_vertex(Kernel::Point_3(p.x(), p.y(), p.z())));
  for (size_t i = 0; i < in.indices.size(); i += 3) {
    const CgalMesh::Face_index f =
        m.add_face(v[in.indices[i]], v[in.indices[i + 1]], v[in.indices[i + 2]]);
    if (f == CgalMesh::null_face()) ++*rejected;
  }
  return m;
}

Triangles from_cgal(CgalMesh& m) {
  m.collect_garbage();
  Triangles t;
  t.points.reserve(m.number_of_vertices());
  for (CgalMesh::Vertex_index v : m.vertices()) {
    const Kernel::Point_3& p = m.point(v);
    t.points.emplace_back(p.x(), p.y(), p.z());
  }
  t.indices.reserve(3 * m.number_of_faces());
  for (CgalMesh::Face_index f : m.faces())
    for (CgalMesh::Vertex_index v : CGAL::vertices_around_face(m.halfedge(f), m))
      t.indices.push_back(uint32_t(v.idx()));
  drop_unused_vertices(t);
  return t;
}

/// CGAL 5.5 edge_collapse with the classic Garland-Heckbert plane quadrics (cost and optimal
/// placement; border edges weighted by the default discontinuity multiplier, 100).
PeerOutput cgal_gh(const Triangles& in, uint64_t target) {
  PeerOutput out;
  CgalMesh m = to_cgal(in, &out.rejected);
  const double t = now();
  SMS::GarlandHeckbert_plane_policies<CgalMesh, Kernel> gh(m);
  SMS::edge_collapse(m, FaceCountStop(target),
                     CGAL::parameters::get_cost(gh.get_cost()).get_placement(gh.get_placement()));
  out.seconds = now() - t;
  out.result = from_cgal(m);
  return out;
}

/// CGAL 5.5 edge_collapse with its defaults: Lindstrom-Turk cost and placement.
PeerOutput cgal_lt(const Triangles& in, uint64_t target) {
  PeerOutput out;
  CgalMesh m = to_cgal(in, &out.rejected);
  const double t = now();
  SMS::edge_collapse(m, FaceCountStop(target));
  out.seconds = now() - t;
  out.result = from_cgal(m);
  return out;
}

struct Peer {
  const char* name;
  std::function<PeerOutput(const Triangles&, uint64_t)> run;
};

}  // namespace

int main(int argc, char** argv) {
  std::vector<Peer> peers;
  peers.push_back({"CGAL 5.5 GH", cgal_gh});
  peers.push_back({"CGAL 5.5 LT", cgal_lt});
  std::vector<std::string> sizes;
  for (int i = 1; i < argc; ++i)  // bench/run.sh passes Google Benchmark's flags: ignored
    if (std::string(argv[i]).rfind("--", 0) != 0) sizes.push_back(argv[i]);
  if (sizes.empty()) sizes = {"bunny", "1M"};
  const std::string work = bench::work_dir();
  const int runs = std::getenv("RUNS") ? std::max(1, std::atoi(std::getenv("RUNS"))) : 1;
  bench::print_header();
  for (const std::string& size : sizes) {
    const std::optional<std::string> in_file = bench::input_file(size, work);
    if (!in_file) continue;
    const std::string& file = *in_file;
    const HalfedgeMesh original = load_mesh(file).mesh;
    const ChunkedMesh orig_view = ChunkedMesh::from_mesh(original);
    const uint64_t F = original.n_faces();
    Triangles input;
    input.points.assign(original.positions().begin(), original.positions().end());
    input.indices.reserve(3 * F);
    for (Face f : original.faces())
      for (Vertex v : original.vertices(f)) input.indices.push_back(v.idx());
    const CompareOptions co = bench::compare_options(F);
    for (double ratio : {0.1, 0.01}) {
      const uint64_t target = uint64_t(F * ratio);
      // the peers take turns, run by run (as in bench_simplify: the machine's speed drifts)
      std::vector<PeerOutput> last(peers.size());
      std::vector<std::vector<double>> times(peers.size());
      for (int run = 0; run < runs; ++run)
        for (size_t i = 0; i < peers.size(); ++i) {
          last[i] = peers[i].run(input, target);
          times[i].push_back(last[i].seconds);
        }
      for (size_t i = 0; i < peers.size(); ++i) {
        const PeerOutput& o = last[i];
        const uint64_t out_faces = o.result.indices.size() / 3;
        if (out_faces == 0) {
          std::printf("%-10s %10llu %6.0f%% %-20s (no faces left)\n", size.c_str(),
                      (unsigned long long)F, ratio * 100, peers[i].name);
          continue;
        }
        BuildReport br;
        HalfedgeMesh m = from_triangles(o.result, &br);
        const ChunkedMesh view = ChunkedMesh::from_mesh(m);
        row(size, F, ratio, peers[i].name, median(times[i]), out_faces,
            compare_meshes(orig_view, view, co));
        if (o.rejected)
          std::printf("%-10s   %s: %llu input triangles refused by its mesh (left out)\n",
                      size.c_str(), peers[i].name, (unsigned long long)o.rejected);
        if (br.degenerate_faces || br.nonmanifold_edges || br.split_vertices)
          std::printf(
              "%-10s   %s: output repaired for compare: %llu degenerate faces, %llu "
              "non-manifold edges, %llu split vertices\n",
              size.c_str(), peers[i].name, (unsigned long long)br.degenerate_faces,
              (unsigned long long)br.nonmanifold_edges, (unsigned long long)br.split_vertices);
      }
    }
  }
  return 0;
}
