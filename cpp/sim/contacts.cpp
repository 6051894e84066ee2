// Contacts and tactile pads: the contact manifolds after a step, and their binning onto texels.
#include "sim/contacts.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "sim/world_impl.hpp"

namespace gpis_grasp::sim {

std::vector<ContactPoint> World::contacts() const {
  const Impl& m = *impl_;
  std::vector<ContactPoint> out;
  const int nm = m.dispatcher->getNumManifolds();
  for (int i = 0; i < nm; ++i) {
    const btPersistentManifold* man = m.dispatcher->getManifoldByIndexInternal(i);
    const Side a = identify(man->getBody0()), b = identify(man->getBody1());
    for (int k = 0; k < man->getNumContacts(); ++k) {
      const btManifoldPoint& pt = man->getContactPoint(k);
      if (pt.getDistance() > 0.0 && pt.getAppliedImpulse() <= 0.0) continue;
      ContactPoint c;
      c.body_a = a.body;
      c.body_b = b.body;
      c.link_a = a.mb >= -1 ? m.primary_link_of_mb[a.mb + 1] : -1;
      c.link_b = b.mb >= -1 ? m.primary_link_of_mb[b.mb + 1] : -1;
      c.world_p_a = eig(pt.getPositionWorldOnA());
      c.world_p_b = eig(pt.getPositionWorldOnB());
      c.world_n_b = eig(pt.m_normalWorldOnB);
      c.normal_force = std::max(0.0, pt.getAppliedImpulse() / options_.time_step);
      c.distance = pt.getDistance();
      out.push_back(c);
    }
  }
  return out;
}

Eigen::Vector3d World::body_contact_force(int body) const {
  object(*impl_, body);
  Eigen::Vector3d f = Eigen::Vector3d::Zero();
  for (const ContactPoint& c : contacts()) {
    // The force on A is along the normal on B (pointing from B to A); on B the opposite.
    if (c.body_a == body) f += c.normal_force * c.world_n_b;
    if (c.body_b == body) f -= c.normal_force * c.world_n_b;
  }
  return f;
}

void World::set_tactile_pads(const std::vector<TactilePadSpec>& pads) {
  Impl& m = *impl_;
  std::vector<int> body;
  std::vector<Eigen::Isometry3d> offsets;
  Eigen::Index texels = -1;
  for (std::size_t p = 0; p < pads.size(); ++p) {
    const TactilePadSpec& s = pads[p];
    const std::string which = "pads[" + std::to_string(p) + "] ('" + s.name + "')";
    const auto it = m.link_index.find(s.link);
    if (it == m.link_index.end())
      throw std::invalid_argument(which + ".link '" + s.link + "' is not a URDF link");
    if (s.positions.rows() == 0 || s.normals.rows() != s.positions.rows() ||
        s.active.size() != s.positions.rows())
      throw std::invalid_argument(which + ": positions has " + std::to_string(s.positions.rows()) +
                                  " rows, normals " + std::to_string(s.normals.rows()) +
                                  ", active " + std::to_string(s.active.size()) +
                                  " (must agree, > 0)");
    if (texels >= 0 && s.positions.rows() != texels)
      throw std::invalid_argument(which + " has " + std::to_string(s.positions.rows()) +
                                  " texels, the first pad " + std::to_string(texels));
    if (!(s.texel_area > 0) || !(s.full_scale > 0) || !(s.spread > 0) || !(s.reach > 0))
      throw std::invalid_argument(which + ": texel_area, full_scale, spread and reach must be > 0");
    if (!s.positions.allFinite() || !s.normals.allFinite())
      throw std::invalid_argument(which + ": positions or normals have non-finite entries");
    texels = s.positions.rows();
    const LinkInfo& l = m.links[static_cast<std::size_t>(it->second)];
    body.push_back(l.body);
    offsets.push_back(l.body_T_link);
  }
  m.pads = pads;
  for (auto& s : m.pads) s.normals.rowwise().normalize();
  m.pad_body = body;
  m.pad_body_T_link = offsets;
  m.pressure_sum =
      RowMatrixXd::Zero(static_cast<Eigen::Index>(pads.size()), std::max<Eigen::Index>(texels, 0));
  m.force_sum = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(pads.size()));
  m.tactile_samples = 0;
  m.last_touches.clear();
}

int World::num_tactile_pads() const { return static_cast<int>(impl_->pads.size()); }

const TactilePadSpec& World::tactile_pad(int pad) const {
  if (pad < 0 || pad >= num_tactile_pads())
    throw std::invalid_argument("pad " + std::to_string(pad) + " out of range");
  return impl_->pads[static_cast<std::size_t>(pad)];
}

void World::Impl::sense_tactile(double dt, bool keep_touches) {
  if (keep_touches) last_touches.clear();
  const int nm = dispatcher->getNumManifolds();
  for (int i = 0; i < nm; ++i) {
    const btPersistentManifold* man = dispatcher->getManifoldByIndexInternal(i);
    const Side a = identify(man->getBody0()), b = identify(man->getBody1());
    const bool robot_a = a.mb >= -1, robot_b = b.mb >= -1;
    if (robot_a == robot_b) continue;
    const int link = robot_a ? a.mb : b.mb;
    const int other = robot_a ? b.body : a.body;
    for (std::size_t p = 0; p < pads.size(); ++p) {
      if (pad_body[p] != link) continue;
      const TactilePadSpec& s = pads[p];
      const Eigen::Isometry3d link_T_world = (world_T_body(link) * pad_body_T_link[p]).inverse();
      for (int k = 0; k < man->getNumContacts(); ++k) {
        const btManifoldPoint& pt = man->getContactPoint(k);
        const double f = pt.getAppliedImpulse() / dt;
        if (!(f > 0.0)) continue;
        // Object's outward normal: the normal on B points from B to A.
        const Eigen::Vector3d n_obj =
            robot_a ? eig(pt.m_normalWorldOnB) : Eigen::Vector3d(-eig(pt.m_normalWorldOnB));
        const Eigen::Vector3d world_p_robot =
            eig(robot_a ? pt.getPositionWorldOnA() : pt.getPositionWorldOnB());
        const Eigen::Vector3d world_p_obj =
            eig(robot_a ? pt.getPositionWorldOnB() : pt.getPositionWorldOnA());
        const Eigen::Vector3d p_link = link_T_world * world_p_robot;
        const Eigen::Vector3d n_link = link_T_world.linear() * n_obj;
        // Bin the contact onto the texels with a Gaussian of the contact patch's size, weights
        // summing to one, each texel reading the force's component along its normal.
        const Eigen::VectorXd d2 =
            (s.positions.rowwise() - p_link.transpose()).rowwise().squaredNorm();
        double nearest = INFINITY;
        for (Eigen::Index t = 0; t < d2.size(); ++t)
          if (s.active[t] > 0.5) nearest = std::min(nearest, d2[t]);
        if (!(nearest <= s.reach * s.reach)) continue;
        Eigen::VectorXd w = (-0.5 * (d2.array() - nearest) / (s.spread * s.spread)).exp().matrix();
        w = w.cwiseProduct(s.active);
        w /= w.sum();
        const double scale = 1.0 / (s.texel_area * s.full_scale);
        double registered = 0.0;
        for (Eigen::Index t = 0; t < w.size(); ++t) {
          if (w[t] < 1e-6) continue;
          const double ft = f * w[t] * std::max(0.0, -n_link.dot(s.normals.row(t)));
          pressure_sum(static_cast<Eigen::Index>(p), t) += ft * scale;
          registered += ft;
        }
        force_sum[static_cast<Eigen::Index>(p)] += registered;
        if (keep_touches && registered > 0.0)
          last_touches.push_back({static_cast<int>(p), other, world_p_obj, n_obj.normalized(), f});
      }
    }
  }
  ++tactile_samples;
}

TactileReading World::tactile() const {
  const Impl& m = *impl_;
  TactileReading r;
  const double k = m.tactile_samples > 0 ? 1.0 / m.tactile_samples : 0.0;
  r.pressure = (m.pressure_sum * k).cwiseMin(1.0);
  r.force = m.force_sum * k;
  r.touches = m.last_touches;
  return r;
}

}  // namespace gpis_grasp::sim
