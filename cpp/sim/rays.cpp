// Ray casts: the closest hit of each ray, robot links included.
#include "sim/rays.hpp"

#include <stdexcept>

#include "sim/world_impl.hpp"

namespace gpis_grasp::sim {

RayHits World::ray_cast(const Eigen::Ref<const Points>& from,
                        const Eigen::Ref<const Points>& to) const {
  if (from.rows() != to.rows())
    throw std::invalid_argument("from has " + std::to_string(from.rows()) + " rows, to has " +
                                std::to_string(to.rows()));
  if (!from.allFinite() || !to.allFinite())
    throw std::invalid_argument("from or to has non-finite entries");
  const Impl& m = *impl_;
  const Eigen::Index n = from.rows();
  RayHits h;
  h.hit = Eigen::VectorXd::Zero(n);
  h.world_p = to;
  h.world_n = Points::Zero(n, 3);
  h.body = Eigen::VectorXi::Constant(n, -1);
  h.link = Eigen::VectorXi::Constant(n, -1);
  h.fraction = Eigen::VectorXd::Ones(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const btVector3 a(from(i, 0), from(i, 1), from(i, 2)), b(to(i, 0), to(i, 1), to(i, 2));
    btCollisionWorld::ClosestRayResultCallback cb(a, b);
    cb.m_collisionFilterMask = kGroupObject | kGroupStatic | kGroupRobot | kGroupBase;
    m.world->rayTest(a, b, cb);
    if (!cb.hasHit()) continue;
    h.hit[i] = 1.0;
    h.world_p.row(i) = eig(cb.m_hitPointWorld).transpose();
    h.world_n.row(i) = eig(cb.m_hitNormalWorld).normalized().transpose();
    h.fraction[i] = cb.m_closestHitFraction;
    const Side s = identify(cb.m_collisionObject);
    h.body[i] = s.body;
    if (s.mb >= -1) h.link[i] = m.primary_link_of_mb[static_cast<std::size_t>(s.mb + 1)];
  }
  return h;
}

}  // namespace gpis_grasp::sim
