#include "imb.hpp"

namespace fluid {

void collide_covered_batch(const ImbCollision& imb, ImbBatch& b) { imb.batch(b); }

void ImbCollision::operator()(const double* fin, double* fout, const CoveredCell& c, Exchange& exchange) const {
  ImbBatch b;
  for (int i = 0; i < ImbBatch::kLanes; ++i) {
    for (int q = 0; q < D3Q19::kQ; ++q) b.fin[q][i] = fin[q];
    b.load(i, c);
  }
  collide_covered_batch(*this, b);  // the fast pass's compiled batch code, not an inlined copy
  for (int q = 0; q < D3Q19::kQ; ++q) fout[q] = b.fout[q][0];
  for (int e = 0; e < c.count; ++e)
    exchange[static_cast<std::size_t>(e)] = {b.exchange[e][0][0], b.exchange[e][1][0], b.exchange[e][2][0]};
}

}  // namespace fluid
