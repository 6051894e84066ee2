// The robot description: the q order (document order, each joint once), links parent first,
// numbers as written, mimic chains resolved, and a clear error for every malformed URDF.
#include <gtest/gtest.h>

#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "robot/description.hpp"
#include "test_helpers.hpp"

namespace gpis_grasp::robot {
namespace {

std::string message(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no exception)";
}

/// Expects f to throw std::invalid_argument whose message contains `part`.
void expect_invalid(const std::function<void()>& f, const std::string& part) {
  EXPECT_THROW(f(), std::invalid_argument);
  const std::string m = message(f);
  EXPECT_NE(m.find(part), std::string::npos) << "message: " << m << "\nexpected: " << part;
}

/// A chain base -> l1 -> l2 -> l3 with joints j1, j2, j3 given as XML snippets (type and extras).
std::string chain(const std::string& j1, const std::string& j2, const std::string& j3) {
  auto joint = [](const std::string& name, const std::string& parent, const std::string& child,
                  const std::string& body) {
    return "<joint name='" + name + "' " + body.substr(0, body.find('>')) + "><parent link='" +
           parent + "'/><child link='" + child + "'/>" + body.substr(body.find('>') + 1) +
           "</joint>";
  };
  return "<robot name='chain'><link name='base'/><link name='l1'/><link name='l2'/>"
         "<link name='l3'/>" +
         joint("j1", "base", "l1", j1) + joint("j2", "l1", "l2", j2) + joint("j3", "l2", "l3", j3) +
         "</robot>";
}

const std::string kRevolute =
    "type='revolute'><axis xyz='0 0 1'/>"
    "<limit lower='-1' upper='1' effort='2' velocity='3'/>";

TEST(Description, TheProjectsRobotHasFourteenActuatedJointsInDocumentOrder) {
  const Description d = parse_urdf_file(gpis_grasp::testing::lwa3_sdh_urdf());
  EXPECT_EQ(d.name, "lwa3_sdh");
  const std::vector<std::string> q = {"arm_1",     "arm_2",     "arm_3",   "arm_4",     "arm_5",
                                      "arm_6",     "arm_7",     "knuckle", "finger_12", "finger_13",
                                      "finger_22", "finger_23", "thumb_2", "thumb_3"};
  EXPECT_EQ(d.actuated_names(), q);
  EXPECT_EQ(d.root().name, "world");
  // Parent before child: every link's parent joint's parent link comes earlier.
  for (std::size_t i = 1; i < d.links.size(); ++i) {
    const Joint& j = d.joints[static_cast<std::size_t>(d.links[i].parent_joint)];
    EXPECT_LT(j.parent_link, static_cast<int>(i)) << d.links[i].name;
    EXPECT_EQ(j.child_link, static_cast<int>(i)) << d.links[i].name;
  }
  // finger_21 follows the knuckle, mirrored.
  const Joint& f21 = d.joints[static_cast<std::size_t>(d.joint_index("finger_21"))];
  ASSERT_TRUE(f21.mimic);
  EXPECT_EQ(f21.mimic->joint, "knuckle");
  EXPECT_EQ(f21.actuated, 7);
  EXPECT_EQ(f21.multiplier, f21.mimic->multiplier);
  EXPECT_EQ(f21.offset, f21.mimic->offset);
  const Joint& arm_1 = d.joints[static_cast<std::size_t>(d.joint_index("arm_1"))];
  EXPECT_EQ(arm_1.actuated, 0);
  EXPECT_EQ(arm_1.multiplier, 1.0);
  EXPECT_EQ(arm_1.offset, 0.0);
  EXPECT_TRUE(arm_1.limits);
}

TEST(Description, KeepsTheNumbersAsWritten) {
  const Description d = parse_urdf(
      "<robot name='r'><link name='base'/>"
      "<link name='l'><inertial><origin xyz='0.1 0.2 0.3'/><mass value='1.5'/>"
      "<inertia ixx='0.1' ixy='0.01' ixz='0.02' iyy='0.2' iyz='0.03' izz='0.3'/></inertial>"
      "<collision><origin xyz='0 0 0.05'/><geometry><cylinder radius='0.02' length='0.1'/>"
      "</geometry></collision>"
      "<collision><geometry><mesh filename='package://x.stl' scale='2 2 2'/></geometry>"
      "</collision></link>"
      "<joint name='j' type='prismatic'><parent link='base'/><child link='l'/>"
      "<origin xyz='1 2 3'/><axis xyz='0 2 0'/>"
      "<limit lower='-0.5' upper='0.25' effort='40' velocity='0.1'/></joint></robot>");
  const Link& l = d.links[static_cast<std::size_t>(d.link_index("l"))];
  ASSERT_TRUE(l.inertial);
  EXPECT_EQ(l.inertial->mass, 1.5);
  EXPECT_EQ(l.inertial->ixy, 0.01);
  EXPECT_EQ(l.inertial->iyz, 0.03);
  EXPECT_EQ(l.inertial->origin.position, Eigen::Vector3d(0.1, 0.2, 0.3));
  ASSERT_EQ(l.collisions.size(), 2u);
  EXPECT_EQ(l.collisions[0].geometry.type, GeometryType::Cylinder);
  EXPECT_EQ(l.collisions[0].geometry.radius, 0.02);
  EXPECT_EQ(l.collisions[0].geometry.length, 0.1);
  EXPECT_EQ(l.collisions[0].origin.position.z(), 0.05);
  EXPECT_EQ(l.collisions[1].geometry.type, GeometryType::Mesh);
  EXPECT_EQ(l.collisions[1].geometry.mesh_filename, "package://x.stl");
  const Joint& j = d.joints[0];
  EXPECT_EQ(j.type, JointType::Prismatic);
  EXPECT_EQ(j.axis, Eigen::Vector3d(0, 2, 0));  // not normalised: each consumer decides
  EXPECT_EQ(j.origin.position, Eigen::Vector3d(1, 2, 3));
  ASSERT_TRUE(j.limits);
  EXPECT_EQ(j.limits->lower, -0.5);
  EXPECT_EQ(j.limits->upper, 0.25);
  EXPECT_EQ(j.limits->effort, 40.0);
  EXPECT_EQ(j.limits->velocity, 0.1);
}

TEST(Description, EachJointOnceInDocumentOrderCommentsAndTransmissionsAside) {
  // j2 is written before j1; a comment mentions j3 first; a transmission repeats j1.
  const std::string xml =
      "<robot name='r'><link name='base'/><link name='a'/><link name='b'/>"
      "<!-- <joint name='j3' type='fixed'> -->"
      "<joint name='j2' type='continuous'><parent link='base'/><child link='b'/></joint>"
      "<joint name='j1' type='continuous'><parent link='base'/><child link='a'/></joint>"
      "<transmission name='t'><joint name='j1'/></transmission></robot>";
  EXPECT_EQ(joint_names_in_document_order(xml), (std::vector<std::string>{"j2", "j1"}));
  const Description d = parse_urdf(xml);
  EXPECT_EQ(d.actuated_names(), (std::vector<std::string>{"j2", "j1"}));
  // Children in q order too: the link under j2 comes before the one under j1.
  ASSERT_EQ(d.links.size(), 3u);
  EXPECT_EQ(d.links[1].name, "b");
  EXPECT_EQ(d.links[2].name, "a");
  EXPECT_EQ(d.root().child_joints, (std::vector<int>{0, 1}));
}

TEST(Description, MimicChainsResolveToTheActuatedJoint) {
  // j3 = 3 j2 + 1, j2 = -2 j1 + 0.5: j3 = -6 j1 + 2.5.
  const Description d =
      parse_urdf(chain(kRevolute, kRevolute + "<mimic joint='j1' multiplier='-2' offset='0.5'/>",
                       kRevolute + "<mimic joint='j2' multiplier='3' offset='1'/>"));
  EXPECT_EQ(d.actuated_names(), (std::vector<std::string>{"j1"}));
  const Joint& j3 = d.joints[2];
  EXPECT_EQ(j3.actuated, 0);
  EXPECT_DOUBLE_EQ(j3.multiplier, -6.0);
  EXPECT_DOUBLE_EQ(j3.offset, 2.5);
  const Joint& j2 = d.joints[1];
  EXPECT_EQ(j2.multiplier, -2.0);
  EXPECT_EQ(j2.offset, 0.5);
}

TEST(Description, MalformedUrdfsGetClearErrors) {
  expect_invalid([] { parse_urdf(""); }, "URDF text is empty");
  expect_invalid([] { parse_urdf("  \n "); }, "URDF text is empty");
  expect_invalid([] { parse_urdf("<robot name='x'><link/></robot>"); },
                 "robot 'x' has a link without a name");
  expect_invalid([] { parse_urdf("<robot name='x'><link name='a'/></robot>"); },
                 "robot 'x' has no actuated joints (0 joints");
  expect_invalid([] { parse_urdf(chain("type='fixed'>", "type='fixed'>", "type='fixed'>")); },
                 "robot 'chain' has no actuated joints (3 joints");
  expect_invalid([] { parse_urdf("not xml at all"); }, "not a valid URDF");
  expect_invalid([] { parse_urdf("<robot name='x'><link name='a'>"); }, "not a valid URDF");
  expect_invalid([] { parse_urdf(chain("type='floating'>", "type='fixed'>", "type='fixed'>")); },
                 "joint 'j1' is floating or planar");
  expect_invalid([] { parse_urdf(chain(kRevolute, "type='planar'>", "type='fixed'>")); },
                 "joint 'j2' is floating or planar");
  expect_invalid(
      [] { parse_urdf(chain("type='continuous'><axis xyz='0 0 0'/>", kRevolute, kRevolute)); },
      "joint 'j1' has a zero axis");
  expect_invalid(
      [] { parse_urdf(chain(kRevolute, kRevolute + "<mimic joint='nope'/>", "type='fixed'>")); },
      "mimic joint 'j2' follows 'nope', which is not a movable joint");
  expect_invalid(
      [] { parse_urdf(chain("type='fixed'>", kRevolute + "<mimic joint='j1'/>", kRevolute)); },
      "mimic joint 'j2' follows 'j1', which is not a movable joint");
  expect_invalid(
      [] {
        parse_urdf(
            chain(kRevolute, kRevolute + "<mimic joint='j3'/>", kRevolute + "<mimic joint='j2'/>"));
      },
      "mimic joints form a cycle");
}

TEST(Description, MissingFilesAndUnknownNamesAreNamed) {
  EXPECT_THROW(read_urdf_file("/no/such/robot.urdf"), FileNotFound);
  EXPECT_NE(message([] { parse_urdf_file("/no/such/robot.urdf"); }).find("/no/such/robot.urdf"),
            std::string::npos);
  const Description d = parse_urdf(chain(kRevolute, kRevolute, kRevolute));
  expect_invalid([&] { d.link_index("l9"); }, "link 'l9'");
  expect_invalid([&] { d.joint_index("j9"); }, "joint 'j9'");
  EXPECT_EQ(d.joint_index("j3"), 2);
  EXPECT_EQ(d.link_index("l3"), 3);
}

}  // namespace
}  // namespace gpis_grasp::robot
