// Out-of-core import. The spatial partition is a kd-tree over face centroids built from a
// uniform sample, as in P. Cignoni, C. Rocchini, C. Montani, R. Scopigno, "External Memory
// Management and Simplification of Huge Meshes", IEEE TVCG 9(4), 2003, and the Nexus
// pipeline (F. Ponchio, "Multiresolution structures for interactive visualization of very
// large 3D datasets", PhD thesis, 2008): faces are routed to leaf buckets on disk, each leaf
// becomes an independent chunk, and vertices shared by several leaves are seam vertices.
//
// Memory. Everything that grows with the input is on disk; what each pass holds in memory is
// charged to the one budget B (ImportOptions::memory_budget):
//   sample  vertex page cache B/4, one batch of face records, the centroid sample (at most
//           B/32)
//   route   vertex page caches B/4 (one per routing thread), vertex-leaf page cache B/8,
//           bucket blocks B/8, batches of face records in flight about B/11
//   build   leaves being built (an estimate per face of the largest leaf; together at most
//           B/2, at least one leaf), chunks kept for the write pass (B/4 at most, and what
//           the leaves being built leave of 3B/4); every chunk's seam records go to a
//           temporary file as soon as it is built
//   match   kept chunks, and the seam records of one range of global ids at a time (as many
//           ranges as needed for a range to fit what the kept chunks leave, B/8 at least); the
//           seam tables found go to a temporary file
//   write   kept chunks, and the chunks being decoded and encoded
// glibc keeps freed blocks in the middle of its heaps resident, so a pass that frees a lot
// would leave RSS at its peak for the next: freed memory is handed back (malloc_trim) between
// passes, and while building whenever RSS climbs towards the budget.
//
// Determinism: the store does not depend on the number of threads or on scheduling. Routing
// threads only compute each face's leaf; faces are appended to the buckets in file order by
// one serial stage. Each chunk is built from its bucket alone; seam records are read back per
// chunk in chunk order; splitting the matching into ranges of global ids gives the tables one
// matching gives (a seam vertex and a border are matched within one range, and each chunk's
// parts are merged in local index order).
#include "ooc/import/importer.h"

#include "ooc/import/import_run.h"

namespace meshpipe {

ImportReport import_mesh(const std::string& input, const std::string& store_path,
                         const ImportOptions& opt) {
  return import_detail::Import(input, store_path, opt).run();
}

}  // namespace meshpipe
