#include "gpis/potential.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

namespace gpis_grasp::gpis {

void check_points(const PointsRef& x, int dim, const char* name) {
  if (x.cols() != dim) {
    throw std::invalid_argument(std::string(name) + " has " + std::to_string(x.cols()) +
                                " columns, expected " + std::to_string(dim) +
                                " (one point of dimension " + std::to_string(dim) + " per row)");
  }
  if (!x.allFinite()) {
    for (Eigen::Index i = 0; i < x.rows(); ++i) {
      if (!x.row(i).allFinite()) {
        throw std::invalid_argument(std::string(name) + " row " + std::to_string(i) +
                                    " holds NaN or inf");
      }
    }
  }
}

const double* dense_rows(const PointsRef& x, RowMatrixXd& storage) {
  if (x.rows() <= 1 || x.outerStride() == x.cols()) return x.data();
  storage = x;
  return storage.data();
}

PotentialValues Potential::evaluate(const PointsRef& x, bool gradient, bool hessian) const {
  const int d = dim();
  check_points(x, d, "points");
  const Eigen::Index n = x.rows();
  PotentialValues out;
  out.value.resize(n);
  if (gradient) out.gradient.resize(n, d);
  if (hessian) out.hessian.resize(n, d * d);
  RowMatrixXd storage;
  const double* data = dense_rows(x, storage);
  evaluate_into(data, n, out.value.data(), gradient ? out.gradient.data() : nullptr,
                hessian ? out.hessian.data() : nullptr);
  return out;
}

ConstantPotential::ConstantPotential(int dim, double value) : dim_(dim), value_(value) {
  if (dim < 1) throw std::invalid_argument("dim must be at least 1, got " + std::to_string(dim));
  if (!std::isfinite(value)) throw std::invalid_argument("value must be finite");
}

void ConstantPotential::evaluate_into(const double*, Eigen::Index n, double* value,
                                      double* gradient, double* hessian) const {
  for (Eigen::Index i = 0; i < n; ++i) value[i] = value_;
  if (gradient) std::fill(gradient, gradient + n * dim_, 0.0);
  if (hessian) std::fill(hessian, hessian + n * dim_ * dim_, 0.0);
}

TranslatedPotential::TranslatedPotential(std::shared_ptr<const Potential> inner,
                                         const Eigen::VectorXd& offset)
    : inner_(std::move(inner)) {
  if (!inner_) throw std::invalid_argument("inner potential must not be null");
  if (inner_->dim() > 192) throw std::invalid_argument("TranslatedPotential: dimension above 192");
  set_offset(offset);
}

void TranslatedPotential::set_offset(const Eigen::VectorXd& offset) {
  const int d = inner_->dim();
  if (offset.size() != d) {
    throw std::invalid_argument("offset has " + std::to_string(offset.size()) +
                                " entries, expected " + std::to_string(d) +
                                " (the inner potential's dimension)");
  }
  if (!offset.allFinite()) throw std::invalid_argument("offset holds NaN or inf");
  offset_ = offset;
}

void TranslatedPotential::evaluate_into(const double* x, Eigen::Index n, double* value,
                                        double* gradient, double* hessian) const {
  constexpr Eigen::Index kBuffer = 192;  // doubles on the stack per chunk
  const Eigen::Index d = offset_.size();
  const Eigen::Index chunk = std::max<Eigen::Index>(1, kBuffer / d);
  std::array<double, kBuffer> shifted;  // d <= kBuffer: checked by the constructor
  for (Eigen::Index i0 = 0; i0 < n; i0 += chunk) {
    const Eigen::Index m = std::min(chunk, n - i0);
    for (Eigen::Index i = 0; i < m; ++i)
      for (Eigen::Index j = 0; j < d; ++j) shifted[i * d + j] = x[(i0 + i) * d + j] - offset_[j];
    inner_->evaluate_into(shifted.data(), m, value + i0, gradient ? gradient + i0 * d : nullptr,
                          hessian ? hessian + i0 * d * d : nullptr);
  }
}

}  // namespace gpis_grasp::gpis
