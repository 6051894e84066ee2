#include "controller/tasks.hpp"

#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace gpis_grasp::controller {

const std::array<const char*, kNumTasks>& task_names() {
  static const std::array<const char*, kNumTasks> names{
      {"palm_position", "hand_axis", "thumb_height", "tip_surface", "opposition",
       "tip_alignment", "proximal_alignment", "joint_limits", "table_collision",
       "object_collision", "finger_collision", "posture", "tactile"}};
  return names;
}

std::vector<FramePoint> GraspFrames::default_object_points() {
  // Palm face (palm link box x in [-0.066, 0.047], y +-0.061, top at z = 0.074) and the tops of the
  // three finger base modules (0.0165 above their joints).
  return {{"palm_link", {0.047, 0.061, 0.074}},  {"palm_link", {0.047, -0.061, 0.074}},
          {"palm_link", {-0.066, 0.061, 0.074}}, {"palm_link", {-0.066, -0.061, 0.074}},
          {"palm_link", {-0.0095, 0.0, 0.074}},  {"finger_11_link", {0.0, 0.0, 0.0165}},
          {"finger_21_link", {0.0, 0.0, 0.0165}}, {"thumb_1_link", {0.0, 0.0, 0.0165}}};
}

std::vector<FramePoint> GraspFrames::default_table_points() {
  return {{"palm_link", {0.047, 0.061, 0.074}},  {"palm_link", {0.047, -0.061, 0.074}},
          {"palm_link", {-0.066, 0.061, 0.074}}, {"palm_link", {-0.066, -0.061, 0.074}},
          {"finger_13_link", {0.0, 0.0, 0.0}},   {"finger_23_link", {0.0, 0.0, 0.0}},
          {"thumb_3_link", {0.0, 0.0, 0.0}}};
}

GraspTasks::GraspTasks(const RobotModel& model, GraspFrames frames, TaskParameters params)
    : model_(model), frames_(std::move(frames)), params_(std::move(params)), n_(model.num_joints()) {
  if (!(params_.hand_axis_up >= 0.0) || !std::isfinite(params_.hand_axis_up)) {
    throw std::invalid_argument("hand_axis_up must be finite and >= 0, got " +
                                std::to_string(params_.hand_axis_up));
  }
  if (!(params_.thumb_rise >= -1.0 && params_.thumb_rise <= 1.0)) {
    throw std::invalid_argument("thumb_rise must be in [-1, 1], got " +
                                std::to_string(params_.thumb_rise));
  }
  if (!(params_.thumb_opposition >= 0.0) || !std::isfinite(params_.thumb_opposition)) {
    throw std::invalid_argument("thumb_opposition must be finite and >= 0, got " +
                                std::to_string(params_.thumb_opposition));
  }
  if (!(params_.joint_limit_margin >= 0.0 && params_.joint_limit_margin < 0.5)) {
    throw std::invalid_argument("joint_limit_margin must be in [0, 0.5)");
  }
  if (!(params_.finger_distance >= 0.0) || !(params_.tactile_stiffness > 0.0) ||
      !std::isfinite(params_.table_margin) || !std::isfinite(params_.object_margin)) {
    throw std::invalid_argument(
        "finger_distance must be >= 0, tactile_stiffness > 0, table_margin and object_margin finite");
  }
  std::vector<FramePoint> pts;
  pts.push_back({frames_.palm, Eigen::Vector3d::Zero()});
  for (const auto& f : frames_.tips) pts.push_back({f, Eigen::Vector3d::Zero()});
  for (const auto& f : frames_.proximal_pads) pts.push_back({f, Eigen::Vector3d::Zero()});
  for (const auto& f : frames_.tip_pads) pts.push_back({f, Eigen::Vector3d::Zero()});
  num_oriented_ = static_cast<int>(pts.size());
  for (const auto& p : frames_.object_points) pts.push_back(p);
  num_object_ = static_cast<int>(frames_.object_points.size());
  num_f_points_ = num_oriented_ + num_object_;
  const int end0 = static_cast<int>(pts.size());
  for (const auto& f : frames_.finger_ends) pts.push_back({f, Eigen::Vector3d::Zero()});
  const int table0 = static_cast<int>(pts.size());
  for (const auto& p : frames_.table_points) pts.push_back(p);

  const int P = static_cast<int>(pts.size());
  point_frame_.resize(P);
  point_local_.resize(P, 3);
  for (int i = 0; i < P; ++i) {
    if (!pts[i].point.allFinite()) {
      throw std::invalid_argument("point in frame '" + pts[i].frame + "' holds NaN or inf");
    }
    point_frame_[i] = model_.frame_index(pts[i].frame);
    point_local_.row(i) = pts[i].point.transpose();
  }
  table_idx_ = {kTip0, kTip0 + 1, kTip0 + 2, end0, end0 + 1, end0 + 2};
  for (int i = table0; i < P; ++i) table_idx_.push_back(i);
  finger_pairs_ = {{kTip0, kTip0 + 1},     {kTip0, kTip0 + 2},     {kTip0 + 1, kTip0 + 2},
                   {end0, end0 + 1}, {end0, end0 + 2}, {end0 + 1, end0 + 2}};
  for (const auto& j : frames_.posture_joints) posture_idx_.push_back(model_.joint_index(j));
  const int np = static_cast<int>(posture_idx_.size());
  if (params_.posture_target.size() == 0) params_.posture_target = Eigen::VectorXd::Zero(np);
  if (params_.posture_target.size() != np || !params_.posture_target.allFinite()) {
    throw std::invalid_argument("posture_target has " + std::to_string(params_.posture_target.size()) +
                                " entries, posture_joints has " + std::to_string(np) +
                                " (or it holds NaN)");
  }

  const Eigen::VectorXd& lo = model_.lower_limits();
  const Eigen::VectorXd& hi = model_.upper_limits();
  limit_lo_.resize(n_);
  limit_hi_.resize(n_);
  for (int j = 0; j < n_; ++j) {
    if (std::isfinite(lo[j]) && std::isfinite(hi[j])) {
      const double m = params_.joint_limit_margin * (hi[j] - lo[j]);
      limit_lo_[j] = lo[j] + m;
      limit_hi_[j] = hi[j] - m;
    } else {
      limit_lo_[j] = -std::numeric_limits<double>::infinity();
      limit_hi_[j] = std::numeric_limits<double>::infinity();
    }
  }
  pressure_ = Eigen::VectorXd::Zero(6);

  state_.ws = model_.make_workspace();
  state_.world_p = Points::Zero(P, 3);
  state_.world_z = Points::Zero(P, 3);
  state_.J_p.assign(P, Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, n_));
  state_.J_z.assign(num_oriented_, Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, n_));
  state_.J_palm_x = Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, n_);
  state_.f = Eigen::VectorXd::Zero(num_f_points_);
  state_.grad_f = Points::Zero(num_f_points_, 3);
  state_.hess_f.setZero(kHessianPoints, 9);

  tasks_.resize(kNumTasks);
  add_task(kPalmPosition, 3);
  add_task(kHandAxis, 1);
  add_task(kThumbHeight, 1);
  add_task(kTipSurface, 3);
  add_task(kOpposition, 1);
  add_task(kTipAlignment, 3);
  add_task(kProximalAlignment, 3);
  add_task(kJointLimits, n_);
  add_task(kTableCollision, static_cast<int>(table_idx_.size()));
  add_task(kObjectCollision, num_object_);
  add_task(kFingerCollision, static_cast<int>(finger_pairs_.size()));
  add_task(kPosture, np);
  add_task(kTactile, 6);
  tasks_[kHandAxis].y_target.setConstant(-1.0);
  tasks_[kTipAlignment].y_target.setConstant(-1.0);
  tasks_[kProximalAlignment].y_target.setConstant(-1.0);
  tasks_[kPosture].y_target = params_.posture_target;
  for (int r = 0; r < np; ++r) tasks_[kPosture].J(r, posture_idx_[r]) = 1.0;
  saved_state_ = state_;
  saved_tasks_ = tasks_;
}

// Same-size Eigen and std::vector assignments reuse their storage: no allocation.
void GraspTasks::save() {
  saved_state_ = state_;
  saved_tasks_ = tasks_;
}

void GraspTasks::restore() {
  state_ = saved_state_;
  tasks_ = saved_tasks_;
}

void GraspTasks::add_task(TaskId id, int dim) {
  TaskVariable& t = tasks_[id];
  t.name = task_names()[id];
  t.y = Eigen::VectorXd::Zero(dim);
  t.y_target = Eigen::VectorXd::Zero(dim);
  t.rho = Eigen::VectorXd::Zero(dim);
  t.J = RowMatrixXd::Zero(dim, n_);
}

Eigen::Vector3d GraspTasks::opposition_sum() const {
  const double w = params_.thumb_opposition;
  return state_.world_z.row(kTip0).transpose() + state_.world_z.row(kTip0 + 1).transpose() +
         w * state_.world_z.row(kTip0 + 2).transpose();
}

double GraspTasks::opposition() const { return opposition_sum().norm(); }

void GraspTasks::alignment_row(int i, double& y, Eigen::Ref<Eigen::RowVectorXd> J,
                               const Eigen::Vector3d& bias) const {
  const Eigen::Vector3d g = state_.grad_f.row(i).transpose();
  const Eigen::Vector3d z = state_.world_z.row(i).transpose();
  const double gn = g.norm();
  if (!(gn > 1e-12)) {  // no direction to align with (a flat spot of f)
    y = 0.0;
    J.setZero();
    return;
  }
  const Eigen::Vector3d n = g / gn;
  const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> H(state_.hess_f.row(i).data());
  if (bias.isZero(0.0)) {
    // d<n, z>/dx = z^T N = (H (z - n <n, z>))^T / |g| with N = (I - n n^T) H / |g| (H symmetric).
    const Eigen::Vector3d v = H * (z - n * n.dot(z)) / gn;
    y = n.dot(z);
    J.noalias() = v.transpose() * state_.J_p[i];
    J.noalias() += n.transpose() * state_.J_z[i];
    return;
  }
  const Eigen::Vector3d u = n + bias;
  const double un = u.norm();
  if (!(un > 1e-12)) {  // the bias cancels the normal: no direction either
    y = 0.0;
    J.setZero();
    return;
  }
  const Eigen::Vector3d m = u / un;
  // dm/dx = (I - m m^T) N / |u|, so d<m, z>/dx = (H (I - n n^T)(I - m m^T) z)^T / (|g| |u|).
  Eigen::Vector3d w = z - m * m.dot(z);
  w -= n * n.dot(w);
  const Eigen::Vector3d v = H * w / (gn * un);
  y = m.dot(z);
  J.noalias() = v.transpose() * state_.J_p[i];
  J.noalias() += m.transpose() * state_.J_z[i];
}

void GraspTasks::check_potential_output() const {
  const GraspState& s = state_;
  auto fail = [&](const char* quantity, int i, double value) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "potential returned a non-finite %s (%g) at (%.6g, %.6g, %.6g)",
                  quantity, value, s.world_p(i, 0), s.world_p(i, 1), s.world_p(i, 2));
    throw std::runtime_error(std::string(buf) + ", a point of frame '" +
                             model_.frame_names()[point_frame_[i]] + "'");
  };
  for (int i = 0; i < num_f_points_; ++i) {
    if (!std::isfinite(s.f[i])) fail("value", i, s.f[i]);
    for (int c = 0; c < 3; ++c) {
      if (!std::isfinite(s.grad_f(i, c))) fail("gradient", i, s.grad_f(i, c));
    }
    if (i < kHessianPoints) {
      for (int c = 0; c < 9; ++c) {
        if (!std::isfinite(s.hess_f(i, c))) fail("Hessian", i, s.hess_f(i, c));
      }
    }
  }
}

void GraspTasks::update(const Eigen::Ref<const Eigen::VectorXd>& q, const gpis::Potential& potential,
                        double table_z, const Eigen::Ref<const Eigen::VectorXd>& pressure) {
  if (potential.dim() != 3) {
    throw std::invalid_argument("potential has dim " + std::to_string(potential.dim()) +
                                ", the controller needs a potential on R^3");
  }
  if (!std::isfinite(table_z)) throw std::invalid_argument("table_z must be finite");
  if (pressure.size() != 0 && pressure.size() != 6) {
    throw std::invalid_argument("pressure has " + std::to_string(pressure.size()) +
                                " entries, expected 6 (tip pads, then proximal pads) or none");
  }
  if (pressure.size() == 6 && !pressure.allFinite()) {
    throw std::invalid_argument("pressure holds NaN or inf");
  }
  GraspState& s = state_;
  model_.update(q, s.ws);  // checks q
  const int P = num_points();
  for (int i = 0; i < P; ++i) {
    const int fr = point_frame_[i];
    const Eigen::Vector3d local = point_local_.row(i).transpose();
    s.world_p.row(i) = (model_.world_R_frame(s.ws, fr) * local + model_.world_p_frame(s.ws, fr)).transpose();
    model_.point_jacobian(s.ws, fr, local, s.J_p[i]);
    if (i < num_oriented_) {
      s.world_z.row(i) = model_.world_R_frame(s.ws, fr).col(2).transpose();
      model_.axis_jacobian(s.ws, fr, Eigen::Vector3d::UnitZ(), s.J_z[i]);
    }
  }
  // Two batched potential calls: Hessians only where an alignment needs them.
  potential.evaluate_into(s.world_p.data(), kHessianPoints, s.f.data(), s.grad_f.data(),
                          s.hess_f.data());
  potential.evaluate_into(s.world_p.row(kHessianPoints).data(), num_f_points_ - kHessianPoints,
                          s.f.data() + kHessianPoints, s.grad_f.row(kHessianPoints).data(), nullptr);
  check_potential_output();

  // palm position
  {
    TaskVariable& t = tasks_[kPalmPosition];
    t.y = s.world_p.row(kPalm).transpose();
    t.J = s.J_p[kPalm];
  }
  // hand axis, tip and proximal alignments
  {
    double y;
    const Eigen::Vector3d up(0.0, 0.0, params_.hand_axis_up);
    alignment_row(kPalm, y, tasks_[kHandAxis].J.row(0), up);
    tasks_[kHandAxis].y[0] = y;
    for (int k = 0; k < 3; ++k) {
      alignment_row(kTip0 + k, y, tasks_[kTipAlignment].J.row(k));
      tasks_[kTipAlignment].y[k] = y;
      alignment_row(kProximal0 + k, y, tasks_[kProximalAlignment].J.row(k));
      tasks_[kProximalAlignment].y[k] = y;
    }
  }
  // thumb height: y = min(0, <x_palm, e_z> + thumb_rise), J = e_z^T dx_palm/dq when active
  {
    const int fr = point_frame_[kPalm];
    TaskVariable& t = tasks_[kThumbHeight];
    const double h = model_.world_R_frame(s.ws, fr)(2, 0) + params_.thumb_rise;
    if (h < 0.0) {
      model_.axis_jacobian(s.ws, fr, Eigen::Vector3d::UnitX(), s.J_palm_x);
      t.y[0] = h;
      t.J.row(0) = s.J_palm_x.row(2);
    } else {
      t.y[0] = 0.0;
      t.J.row(0).setZero();
    }
  }
  // tips on the surface: y = f(tip), J = grad f^T J_p
  {
    TaskVariable& t = tasks_[kTipSurface];
    for (int k = 0; k < 3; ++k) {
      t.y[k] = s.f[kTip0 + k];
      t.J.row(k).noalias() = s.grad_f.row(kTip0 + k) * s.J_p[kTip0 + k];
    }
  }
  // opposition: y = |c|^2, c = z_tip1 + z_tip2 + w z_thumb, J = 2 c^T (J_z1 + J_z2 + w J_zt)
  {
    TaskVariable& t = tasks_[kOpposition];
    const Eigen::Vector3d c = opposition_sum();
    t.y[0] = c.squaredNorm();
    t.J.row(0).noalias() = 2.0 * c.transpose() * s.J_z[kTip0];
    t.J.row(0).noalias() += 2.0 * c.transpose() * s.J_z[kTip0 + 1];
    t.J.row(0).noalias() += (2.0 * params_.thumb_opposition) * c.transpose() * s.J_z[kTip0 + 2];
  }
  // joint limits: y_j = min(0, q_j - lo_j) + max(0, q_j - hi_j) inside the margin corners
  {
    TaskVariable& t = tasks_[kJointLimits];
    for (int j = 0; j < n_; ++j) {
      double y = 0.0;
      if (q[j] < limit_lo_[j]) y = q[j] - limit_lo_[j];
      if (q[j] > limit_hi_[j]) y = q[j] - limit_hi_[j];
      t.y[j] = y;
      t.J(j, j) = y != 0.0 ? 1.0 : 0.0;
    }
  }
  // table: y = min(0, z - table_z - margin), J = e_z^T J_p when active
  {
    TaskVariable& t = tasks_[kTableCollision];
    for (int r = 0; r < t.dim(); ++r) {
      const int i = table_idx_[r];
      const double h = s.world_p(i, 2) - table_z - params_.table_margin;
      if (h < 0.0) {
        t.y[r] = h;
        t.J.row(r) = s.J_p[i].row(2);
      } else {
        t.y[r] = 0.0;
        t.J.row(r).setZero();
      }
    }
  }
  // object through f: y = min(0, f - f_margin), J = grad f^T J_p when active
  {
    TaskVariable& t = tasks_[kObjectCollision];
    for (int r = 0; r < num_object_; ++r) {
      const int i = kObject0 + r;
      const double h = s.f[i] - params_.object_margin;
      if (h < 0.0) {
        t.y[r] = h;
        t.J.row(r).noalias() = s.grad_f.row(i) * s.J_p[i];
      } else {
        t.y[r] = 0.0;
        t.J.row(r).setZero();
      }
    }
  }
  // finger against finger: y = min(0, |p_a - p_b| - distance), J = u^T (J_a - J_b)
  {
    TaskVariable& t = tasks_[kFingerCollision];
    for (int r = 0; r < t.dim(); ++r) {
      const int a = finger_pairs_[r][0], b = finger_pairs_[r][1];
      const Eigen::Vector3d d = (s.world_p.row(a) - s.world_p.row(b)).transpose();
      const double dist = d.norm();
      const double h = dist - params_.finger_distance;
      if (h < 0.0 && dist > 1e-12) {
        t.y[r] = h;
        const Eigen::Vector3d u = d / dist;
        t.J.row(r).noalias() = u.transpose() * s.J_p[a];
        t.J.row(r).noalias() -= u.transpose() * s.J_p[b];
      } else {
        t.y[r] = 0.0;
        t.J.row(r).setZero();
      }
    }
  }
  // posture: y = q_hand (J is constant, set at construction)
  {
    TaskVariable& t = tasks_[kPosture];
    for (int r = 0; r < t.dim(); ++r) t.y[r] = q[posture_idx_[r]];
  }
  // tactile: y = measured pressure; J models pressure = stiffness * pad motion along its normal
  {
    TaskVariable& t = tasks_[kTactile];
    if (pressure.size() == 6) {
      t.y = pressure;
    } else {
      t.y.setZero();
    }
    for (int k = 0; k < 6; ++k) {
      const int i = k < 3 ? kTipPad0 + k : kProximal0 + (k - 3);
      t.J.row(k).noalias() = params_.tactile_stiffness * s.world_z.row(i) * s.J_p[i];
    }
  }
}

}  // namespace gpis_grasp::controller
