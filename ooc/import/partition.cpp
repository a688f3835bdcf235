// Import pass 2: the kd-tree of the chunks from a uniform sample of face centroids (the
// partition of Cignoni et al. 2003, cited in importer.cpp).
#include "ooc/import/import_run.h"

namespace meshpipe {
namespace import_detail {

void Import::partition() {
  {
    const uint64_t expected_leaves = std::max<uint64_t>(1, (nf + chunk_faces - 1) / chunk_faces);
    uint64_t want = std::min<uint64_t>(nf, std::max<uint64_t>(4096, 256 * expected_leaves));
    // The sample grows with the input: it may take B/32 (which caps it only beyond about
    // a billion faces at a 1 GiB budget).
    want = std::min<uint64_t>(want, std::max<uint64_t>(4096, budget / 32 / 12));
    const uint64_t step = std::max<uint64_t>(1, want ? nf / want : 1);
    std::vector<Eigen::Vector3f> sample;
    sample.reserve(nf / step + 1);
    PagedFile pos(vpath, kPage, std::max<uint64_t>(kPage, budget / 4), false);
    FaceReader fr(fpath, ib, fcomp, ccomp, nf);
    FaceBatchBuf b;
    while (fr.next(b, batch_bytes)) {
      for (uint64_t i = (b.first + step - 1) / step * step; i < b.first + b.count(); i += step)
        sample.push_back(centroid(pos, rec, b, i - b.first));
      report(0.3 + 0.05 * double(b.first + b.count()) / double(nf));
    }
    if (sample.empty()) sample.push_back(Eigen::Vector3f::Zero());
    tree.build(sample, double(nf) / double(sample.size()), double(chunk_faces));
  }
  L = tree.leaves;
}

}  // namespace import_detail
}  // namespace meshpipe
