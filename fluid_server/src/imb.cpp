#include "imb.hpp"

namespace fluid {

void collide_covered_cell(const ImbCollision& imb, const double* fin, double* fout, const CoveredCell& c,
                          Exchange& exchange) {
  imb(fin, fout, c, exchange);
}

}  // namespace fluid
