#include "kappa/models/urdf_loader.h"

#include "kappa/models/simbody_manipulator.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <pthread.h>
#include <unistd.h>

#include <console_bridge/console.h>
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace kappa::models {
namespace {

using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::ThrowsMessage;

const std::string kUrdfDir = KAPPA_URDF_DIR;

// The files WriteTemp wrote, removed when the test process exits (a run used to leave one per call behind).
class TempFiles {
 public:
  ~TempFiles() {
    for (const std::string& path : paths_) std::remove(path.c_str());
  }
  std::string Add(std::string path) {
    paths_.push_back(path);
    return path;
  }

 private:
  std::vector<std::string> paths_;
};

// Writes `xml` to a fresh file in the test's temporary directory and returns its path. ctest runs each test
// in its own process, in parallel: the process id keeps their files apart.
std::string WriteTemp(const std::string& xml) {
  static TempFiles files;
  static int counter = 0;
  const std::string path =
      files.Add(fmt::format("{}/kappa_urdf_loader_test_{}_{}.urdf", ::testing::TempDir(), ::getpid(), counter++));
  std::ofstream(path) << xml;
  return path;
}

struct OneJoint {
  std::string type = "revolute";
  std::string axis = "<axis xyz=\"0 0 1\"/>";
  std::string extra = "<limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/><dynamics damping=\"0.5\"/>";
  std::string inertial =
      "<inertial><origin xyz=\"0.1 0 0\"/><mass value=\"1.5\"/>"
      "<inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.02\" iyz=\"0\" izz=\"0.02\"/></inertial>";

  // A robot "probe": world --joint "hinge"--> link "arm".
  std::string Xml() const {
    return fmt::format(
        R"(<?xml version="1.0"?>
<robot name="probe">
  <link name="world"/>
  <joint name="hinge" type="{}">
    <parent link="world"/><child link="arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    {}
    {}
  </joint>
  <link name="arm">{}</link>
</robot>)",
        type, axis, extra, inertial);
  }
};

// Loads the URDF text from a temporary file and returns the exception's message (or "" if none).
template <typename Exception>
std::string LoadError(const std::string& xml, std::string* path_out) {
  *path_out = WriteTemp(xml);
  try {
    UrdfModel::FromFile(*path_out);
  } catch (const Exception& e) {
    return e.what();
  }
  return "";
}

std::string InvalidArgument(const OneJoint& robot, std::string* path) {
  return LoadError<std::invalid_argument>(robot.Xml(), path);
}

TEST(UrdfLoaderTest, LoadsThePaperArm) {
  const UrdfModel model = UrdfModel::FromFile(kUrdfDir + "/two_link_arm.urdf");
  EXPECT_EQ(model.robot_name(), "two_link_arm");
  EXPECT_EQ(model.num_dofs(), 2);
  EXPECT_THAT(model.joint_names(), ElementsAre("shoulder", "elbow"));
  ASSERT_EQ(model.joints().size(), 2u);
  EXPECT_EQ(model.joints()[0].type, "revolute");
  EXPECT_DOUBLE_EQ(model.joints()[0].damping, 5.3);
  EXPECT_DOUBLE_EQ(model.joints()[1].damping, 1.1);
  EXPECT_EQ(model.gravity(), Eigen::Vector3d(0, 0, -9.81));
  EXPECT_THAT(model.source(), HasSubstr("two_link_arm.urdf"));
  // <limit lower="-3.14159" upper="3.14159" effort="5" velocity="10"/> on both joints.
  const JointLimits limits = model.joint_limits();
  EXPECT_EQ(limits.lower, Eigen::Vector2d(-3.14159, -3.14159));
  EXPECT_EQ(limits.upper, Eigen::Vector2d(3.14159, 3.14159));
  EXPECT_EQ(limits.velocity, Eigen::Vector2d(10, 10));
  EXPECT_EQ(limits.effort, Eigen::Vector2d(5, 5));
}

TEST(UrdfLoaderTest, LoadsThePlanarAndSpatialArms) {
  const UrdfModel planar = UrdfModel::FromFile(kUrdfDir + "/planar_three_link.urdf", Eigen::Vector3d(0, -9.81, 0));
  EXPECT_THAT(planar.joint_names(), ElementsAre("joint1", "joint2", "joint3"));
  EXPECT_EQ(planar.joints()[2].type, "continuous");
  EXPECT_EQ(planar.gravity(), Eigen::Vector3d(0, -9.81, 0));

  // The fixed tool mount gives no coordinate; "wrist" has no <dynamics>.
  const UrdfModel spatial = UrdfModel::FromFile(kUrdfDir + "/spatial_arm.urdf");
  EXPECT_THAT(spatial.joint_names(), ElementsAre("yaw", "pitch", "extend", "wrist"));
  EXPECT_EQ(spatial.joints()[2].type, "prismatic");
  EXPECT_DOUBLE_EQ(spatial.joints()[2].damping, 4.0);
  EXPECT_DOUBLE_EQ(spatial.joints()[3].damping, 0.0);
}

TEST(UrdfLoaderTest, CoordinatesFollowDocumentOrderDepthFirst) {
  // urdfdom sorts child joints by name ("a_..." before "z_..."); the coordinates must not.
  const std::string link = R"(<inertial><mass value="1"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>)";
  const auto joint = [](const std::string& name, const std::string& type, const std::string& parent,
                        const std::string& child) {
    return fmt::format(R"(<joint name="{}" type="{}"><parent link="{}"/><child link="{}"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>)",
                       name, type, parent, child);
  };
  const std::string xml = fmt::format(
      R"(<robot name="tree"><link name="world"/><link name="a">{0}</link><link name="b">{0}</link>
         <link name="c">{0}</link><link name="d">{0}</link><link name="e">{0}</link>{1}{2}{3}{4}{5}</robot>)",
      link, joint("z_first", "revolute", "world", "a"), joint("m_branch2", "continuous", "world", "d"),
      joint("b_under_a", "prismatic", "a", "b"), joint("a_weld", "fixed", "b", "c"),
      joint("c_under_c", "revolute", "c", "e"));
  const UrdfModel model = UrdfModel::FromString(xml, "tree.urdf");
  EXPECT_THAT(model.joint_names(), ElementsAre("z_first", "b_under_a", "c_under_c", "m_branch2"));
}

TEST(UrdfLoaderTest, NonAsciiUtf8NamesLoad) {
  // The UTF-8 check refuses malformed text only: a document in UTF-8 with accented and CJK names loads,
  // with or without a byte-order mark, and the names come back byte for byte.
  OneJoint robot;
  std::string xml = robot.Xml();
  const auto replace = [&xml](const std::string& from, const std::string& to) {
    for (std::size_t at = xml.find(from); at != std::string::npos; at = xml.find(from, at + to.size())) {
      xml.replace(at, from.size(), to);
    }
  };
  replace("\"hinge\"", "\"\xC3\xA9paule_\xE8\x82\xA9\"");  // "épaule_肩"
  replace("\"arm\"", "\"bras_\xF0\x9F\xA6\xBE\"");         // a 4-byte character
  for (const std::string& text : {xml, "\xEF\xBB\xBF" + xml}) {
    const UrdfModel model = UrdfModel::FromString(text, "utf8.urdf");
    EXPECT_THAT(model.joint_names(), ElementsAre("\xC3\xA9paule_\xE8\x82\xA9"));
  }
}

TEST(UrdfLoaderTest, TextThatIsNotUtf8IsRefusedBeforeAnyXmlParser) {
  // TinyXML (under urdfdom) steps over a UTF-8 sequence by its lead byte's length without looking for the
  // end of the text; fed these it reads past the buffer. Each must be refused by the loader's own check,
  // which names the byte and where it is.
  const std::string head = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<robot name=\"a";
  struct Case {
    std::string text;
    std::string expected;
  };
  const Case cases[] = {
      {head + "\xF0", "byte 0xF0 at line 2, column 15 (byte offset 53)"},
      {head + "\xF0\x9F", "byte 0xF0 at line 2, column 15"},
      {head + "\xE8\x82", "byte 0xE8 at line 2, column 15"},
      {head + "\xC3", "byte 0xC3 at line 2, column 15"},
      {head + "\xF0\x9F\xA6\xBE\xE8", "byte 0xE8 at line 2, column 16"},
      {head + "\xED\xA0\x80\"/>", "byte 0xED at line 2, column 15"},  // a UTF-16 surrogate
      {head + "\xF5\x80\x80\x80\"/>", "byte 0xF5 at line 2, column 15"},  // beyond U+10FFFF
  };
  for (const Case& c : cases) {
    try {
      UrdfModel::FromString(c.text, "cut.urdf");
      ADD_FAILURE() << "loaded " << c.text;
    } catch (const std::invalid_argument& e) {
      EXPECT_THAT(e.what(), AllOf(HasSubstr("URDF 'cut.urdf'"), HasSubstr(c.expected), HasSubstr("not valid UTF-8")));
    }
  }
}

TEST(UrdfLoaderTest, MissingFile) {
  const std::string path = ::testing::TempDir() + "/kappa_no_such_robot.urdf";
  EXPECT_THROW(
      {
        try {
          UrdfModel::FromFile(path);
        } catch (const std::runtime_error& e) {
          EXPECT_THAT(e.what(), AllOf(HasSubstr(path), HasSubstr("no such file")));
          throw;
        }
      },
      std::runtime_error);
  // A relative path names the working directory it was looked for in (an absolute one need not).
  const std::string cwd = std::filesystem::current_path().string();
  EXPECT_THAT([] { UrdfModel::FromFile("models/urdf/kappa_no_such_robot.urdf"); },
              ThrowsMessage<std::runtime_error>(HasSubstr(
                  "URDF file 'models/urdf/kappa_no_such_robot.urdf': no such file in the working directory '" + cwd + "'")));
  EXPECT_THAT([&] { UrdfModel::FromFile(path); }, ThrowsMessage<std::runtime_error>(Not(HasSubstr("working directory"))));
}

TEST(UrdfLoaderTest, UnreadableFile) {
  const std::string path = ::testing::TempDir();  // a directory
  try {
    UrdfModel::FromFile(path);
    ADD_FAILURE() << "loaded a directory";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), AllOf(HasSubstr(path), HasSubstr("not a regular file")));
  }
}

TEST(UrdfLoaderTest, MalformedXmlCarriesUrdfdomsMessageAndPrintsNothing) {
  std::string path;
  ::testing::internal::CaptureStderr();
  const std::string message = LoadError<std::invalid_argument>("<robot name=\"x\"><link name=", &path);
  const std::string printed = ::testing::internal::GetCapturedStderr();
  EXPECT_THAT(message, AllOf(HasSubstr(path), HasSubstr("not a valid URDF"), HasSubstr("urdfdom says: "),
                             HasSubstr("XML error")));
  EXPECT_EQ(printed, "");
  // A file cut short: TinyXML has no position for it (it said "line 0, column 0").
  std::string xml = OneJoint().Xml();
  xml.resize(xml.find("<mass value=\"1.5\"/>") + 19);
  EXPECT_THAT(LoadError<std::invalid_argument>(xml, &path),
              AllOf(HasSubstr("XML error at the end of the text"), HasSubstr("is the file cut short?"),
                    ::testing::Not(HasSubstr("line 0"))));
  // Text with no element at all is not XML, not a file cut short (a user review).
  for (const char* text : {"not xml", ""}) {
    EXPECT_THAT(LoadError<std::invalid_argument>(text, &path),
                AllOf(HasSubstr("no element in the text; is it an XML file?"), ::testing::Not(HasSubstr("cut short"))))
        << "'" << text << "'";
  }
}

TEST(UrdfLoaderTest, UrdfdomDiagnosisIsPassedOn) {
  // A revolute joint without <limit> is refused by urdfdom itself.
  OneJoint robot;
  robot.extra = "";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path),
              AllOf(HasSubstr(path), HasSubstr("urdfdom says"), HasSubstr("hinge"), HasSubstr("limit")));
}

TEST(UrdfLoaderTest, ZeroAxis) {
  OneJoint robot;
  robot.axis = "<axis xyz=\"0 0 0\"/>";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path),
              AllOf(HasSubstr(path), HasSubstr("joint 'hinge'"), HasSubstr("<axis xyz>"), HasSubstr("0 0 0"),
                    HasSubstr("zero vector")));
}

TEST(UrdfLoaderTest, NanAxis) {
  OneJoint robot;
  robot.axis = "<axis xyz=\"nan 0 1\"/>";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path), AllOf(HasSubstr(path), HasSubstr("joint 'hinge'"),
                                                   HasSubstr("<axis xyz>"), HasSubstr("nan 0 1"),
                                                   HasSubstr("not finite")));
}

TEST(UrdfLoaderTest, MissingMass) {
  OneJoint robot;
  robot.inertial = R"(<inertial><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>)";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path), AllOf(HasSubstr(path), HasSubstr("link 'arm'"),
                                                   HasSubstr("<inertial><mass>"), HasSubstr("missing")));
}

TEST(UrdfLoaderTest, NonPositiveMass) {
  for (const std::string value : {"-1.5", "0"}) {
    OneJoint robot;
    robot.inertial = fmt::format(
        R"(<inertial><mass value="{}"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>)",
        value);
    std::string path;
    EXPECT_THAT(InvalidArgument(robot, &path),
                AllOf(HasSubstr(path), HasSubstr("link 'arm'"), HasSubstr("<inertial><mass value>"),
                      HasSubstr(fmt::format("is {},", std::stod(value))), HasSubstr("must be > 0")));
  }
}

TEST(UrdfLoaderTest, NanMass) {
  OneJoint robot;
  robot.inertial =
      R"(<inertial><mass value="nan"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>)";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path), AllOf(HasSubstr(path), HasSubstr("link 'arm'"),
                                                   HasSubstr("<inertial><mass value>"), HasSubstr("nan"),
                                                   HasSubstr("not finite")));
}

TEST(UrdfLoaderTest, NonNumericMass) {
  // urdfdom reads this as mass 0 and returns a model.
  OneJoint robot;
  robot.inertial =
      R"(<inertial><mass value="abc"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>)";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path), AllOf(HasSubstr(path), HasSubstr("link 'arm'"),
                                                   HasSubstr("<inertial><mass value>"), HasSubstr("\"abc\""),
                                                   HasSubstr("not a number")));
}

TEST(UrdfLoaderTest, MissingInertia) {
  OneJoint robot;
  robot.inertial = R"(<inertial><mass value="1"/></inertial>)";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path), AllOf(HasSubstr(path), HasSubstr("link 'arm'"),
                                                   HasSubstr("<inertial><inertia>"), HasSubstr("missing")));
}

TEST(UrdfLoaderTest, MissingInertiaComponent) {
  OneJoint robot;
  robot.inertial = R"(<inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0"/></inertial>)";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path), AllOf(HasSubstr(path), HasSubstr("link 'arm'"),
                                                   HasSubstr("<inertial><inertia izz>"), HasSubstr("missing")));
}

TEST(UrdfLoaderTest, MissingInertialOnAMovingLink) {
  OneJoint robot;
  robot.inertial = "";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path),
              AllOf(HasSubstr(path), HasSubstr("link 'arm'"), HasSubstr("<inertial>"), HasSubstr("missing")));
}

TEST(UrdfLoaderTest, InertiaNotPositiveSemiDefinite) {
  // Diagonal 1, 1, 1 with ixy = 2: principal moments −1, 1, 3.
  OneJoint robot;
  robot.inertial = R"(<inertial><mass value="1"/><inertia ixx="1" ixy="2" ixz="0" iyy="1" iyz="0" izz="1"/>
                      </inertial>)";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path),
              AllOf(HasSubstr(path), HasSubstr("link 'arm'"), HasSubstr("<inertial><inertia>"),
                    HasSubstr("not positive semi-definite"), HasSubstr("ixy=2")));
}

TEST(UrdfLoaderTest, InertiaViolatesTriangleInequality) {
  // The paper arm's link 1 with the "small" x and y moments: 0.01 + 0.01 < 2.422.
  OneJoint robot;
  robot.inertial = R"(<inertial><mass value="4"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="2.422"/></inertial>)";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path),
              AllOf(HasSubstr(path), HasSubstr("link 'arm'"), HasSubstr("<inertial><inertia>"),
                    HasSubstr("triangle inequality"), HasSubstr("izz=2.422")));
  // The tolerance is a billionth of the largest moment (rounding in a file that states a thin rod exactly):
  // a tensor that breaks the inequality by 5e-8 of its size is refused; the exact thin rod (1 + 1 = 2)
  // loads. (A mutation review: a tolerance a thousand times looser passed the broken one to Simbody.)
  OneJoint broken;
  broken.inertial = R"(<inertial><mass value="1"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="2.0000001"/></inertial>)";
  EXPECT_THAT(InvalidArgument(broken, &path),
              AllOf(HasSubstr("link 'arm'"), HasSubstr("triangle inequality"), HasSubstr("izz=2.0000001")));
  OneJoint rod;
  rod.inertial = R"(<inertial><mass value="1"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="2"/></inertial>)";
  EXPECT_NO_THROW(UrdfModel::FromFile(WriteTemp(rod.Xml())));
}

// The tolerance had a floor of 1e-9 kg m^2: a 1 g part whose tensors are all below it passed with a
// negative moment about an axis (−3e-10) or a broken triangle inequality (factor 5), to fail later in
// Simbody naming no link, or to be simulated.
TEST(UrdfLoaderTest, SmallLinksGetTheSameInertiaChecksAsLargeOnes) {
  const std::pair<const char*, const char*> cases[] = {
      {R"(ixx="1e-10" ixy="4e-10" ixz="0" iyy="1e-10" iyz="0" izz="1e-10")", "not positive semi-definite"},
      {R"(ixx="1e-10" ixy="0" ixz="0" iyy="1e-10" iyz="0" izz="1e-9")", "triangle inequality"},
      {R"(ixx="-9e-10" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9")", "not positive semi-definite"},
  };
  for (const auto& [tensor, why] : cases) {
    OneJoint robot;
    robot.inertial = fmt::format(R"(<inertial><mass value="0.001"/><inertia {}/></inertial>)", tensor);
    std::string path;
    EXPECT_THAT(InvalidArgument(robot, &path), AllOf(HasSubstr("link 'arm'"), HasSubstr("<inertial><inertia>"), HasSubstr(why)))
        << tensor;
  }
  // The same tensors scaled up by 1e10 were refused all along; scaled physical ones still load.
  OneJoint small;
  small.inertial = R"(<inertial><mass value="0.001"/><inertia ixx="1e-10" ixy="0" ixz="0" iyy="2e-10" iyz="0" izz="3e-10"/></inertial>)";
  EXPECT_NO_THROW(UrdfModel::FromFile(WriteTemp(small.Xml())));
}

// The root link is Ground and its <inertial> is documented as ignored, but a zero mass there refused the
// file; a link welded by a fixed joint may omit <inertial>, but stating it massless was refused.
TEST(UrdfLoaderTest, InertialsTheModelDoesNotUseDoNotFailTheLoad) {
  const std::string arm = R"(<link name="arm"><inertial><mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>)";
  const std::string hinge = R"(<joint name="hinge" type="continuous"><parent link="base"/><child link="arm"/>
      <axis xyz="0 0 1"/></joint>)";
  for (const std::string base : {R"(<inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>)",
                                 R"(<inertial><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>)",
                                 R"(<inertial><mass value="-3"/></inertial>)"}) {
    const std::string xml = "<robot name=\"r\"><link name=\"base\">" + base + "</link>" + hinge + arm + "</robot>";
    EXPECT_NO_THROW(UrdfModel::FromFile(WriteTemp(xml))) << base;
  }
  // A massless welded tool, stated: the same model as omitting <inertial>.
  const std::string tool = R"(<joint name="weld" type="fixed"><parent link="arm"/><child link="tool"/></joint>)";
  const std::string massless = R"(<link name="tool"><inertial><mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>)";
  const auto robot = [&](const std::string& tool_link) {
    return "<robot name=\"r\"><link name=\"base\"/>" + hinge + arm + tool + tool_link + "</robot>";
  };
  const UrdfModel stated = UrdfModel::FromFile(WriteTemp(robot(massless)));
  const UrdfModel omitted = UrdfModel::FromFile(WriteTemp(robot(R"(<link name="tool"/>)")));
  // The arm alone: mass 1 at the hinge, izz = 0.01 about the z hinge, so M = 0.01 at any q; a massless
  // tool adds nothing, stated or omitted.
  for (const UrdfModel* model : {&stated, &omitted}) {
    Eigen::MatrixXd M(1, 1);
    SimbodyManipulator(*model).CalcMassMatrix(Eigen::VectorXd::Constant(1, 0.7), M);
    EXPECT_NEAR(M(0, 0), 0.01, 1e-15);
  }
  // A massless link with an inertia is not physical, and a moving link still needs a mass.
  std::string path;
  EXPECT_THAT(LoadError<std::invalid_argument>(robot(R"(<link name="tool"><inertial><mass value="0"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>)"), &path),
              AllOf(HasSubstr("link 'tool'"), HasSubstr("<inertial><inertia ixx> is 0.1 with a mass of 0")));
  OneJoint moving;
  moving.inertial = R"(<inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>)";
  EXPECT_THAT(InvalidArgument(moving, &path), HasSubstr("<inertial><mass value> is 0, must be > 0 kg"));
}

// Moving links with no mass of their own between joints: a gimbal's middle frame, the x and y stages of a
// planar base. They were refused unless a link with a mass was welded to them; the dynamics is that of the
// massive link they carry, checked against the closed forms.
TEST(UrdfLoaderTest, MasslessMovingLinksThatCarryAMassLoad) {
  const auto pin = [](const std::string& name, const std::string& type, const std::string& parent,
                      const std::string& child, const std::string& axis) {
    return fmt::format(R"(<joint name="{}" type="{}"><parent link="{}"/><child link="{}"/><axis xyz="{}"/>
        <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>)",
                       name, type, parent, child, axis);
  };
  // Gimbal: yaw ψ about z, then pitch φ about y, into a body with central inertia diag(Ixx, Iyy, Izz) at the
  // common joint origin. In body axes ω = (−sin φ ψ̇, φ̇, cos φ ψ̇), so M = diag(Ixx sin²φ + Izz cos²φ, Iyy).
  const double Ixx = 0.3, Iyy = 0.2, Izz = 0.1;
  const std::string body = fmt::format(R"(<link name="body"><inertial><mass value="2"/>
      <inertia ixx="{}" ixy="0" ixz="0" iyy="{}" iyz="0" izz="{}"/></inertial></link>)",
                                       Ixx, Iyy, Izz);
  const std::string gimbal = "<robot name=\"gimbal\"><link name=\"base\"/>" + pin("yaw", "continuous", "base", "ring", "0 0 1") +
                             "<link name=\"ring\"/>" + pin("pitch", "revolute", "ring", "body", "0 1 0") + body + "</robot>";
  SimbodyDynamics dynamics(UrdfModel::FromFile(WriteTemp(gimbal)));
  for (const double phi : {0.0, 0.7, -1.3}) {
    const Eigen::Vector2d q(0.4, phi);
    Eigen::MatrixXd M(2, 2);
    dynamics.CalcMassMatrix(q, M);
    const double s = std::sin(phi), c = std::cos(phi);
    EXPECT_NEAR(M(0, 0), Ixx * s * s + Izz * c * c, 1e-15) << phi;
    EXPECT_NEAR(M(1, 1), Iyy, 1e-15) << phi;
    EXPECT_NEAR(M(0, 1), 0, 1e-15) << phi;
    // At rest gravity (along −z, through the joint origin, which is the mass centre) does nothing.
    Eigen::VectorXd qddot(2);
    dynamics.CalcAcceleration(q, Eigen::Vector2d::Zero(), Eigen::Vector2d(1, 1), qddot);
    EXPECT_NEAR(qddot[0], 1 / (Ixx * s * s + Izz * c * c), 1e-12) << phi;
    EXPECT_NEAR(qddot[1], 1 / Iyy, 1e-12) << phi;
  }
  // Planar base: x and y slides, then yaw θ, into a body of mass m, mass centre at distance d along its x,
  // central izz = I. M = [[m, 0, −m d sin θ], [0, m, m d cos θ], [·, ·, I + m d²]] (symmetric).
  const double m = 2, d = 0.1, I = 0.5;
  const std::string base = "<robot name=\"planar\"><link name=\"world\"/>" + pin("x", "prismatic", "world", "x_stage", "1 0 0") +
                           "<link name=\"x_stage\"/>" + pin("y", "prismatic", "x_stage", "y_stage", "0 1 0") +
                           "<link name=\"y_stage\"/>" + pin("theta", "continuous", "y_stage", "cart", "0 0 1") +
                           fmt::format(R"(<link name="cart"><inertial><origin xyz="{} 0 0"/><mass value="{}"/>
      <inertia ixx="0.4" ixy="0" ixz="0" iyy="0.4" iyz="0" izz="{}"/></inertial></link></robot>)",
                                       d, m, I);
  SimbodyDynamics planar(UrdfModel::FromFile(WriteTemp(base)));
  const double theta = 0.9;
  Eigen::MatrixXd M(3, 3);
  planar.CalcMassMatrix(Eigen::Vector3d(0.5, -0.2, theta), M);
  Eigen::Matrix3d expected;
  expected << m, 0, -m * d * std::sin(theta), 0, m, m * d * std::cos(theta), -m * d * std::sin(theta),
      m * d * std::cos(theta), I + m * d * d;
  EXPECT_LT((M - expected).cwiseAbs().maxCoeff(), 1e-14) << M;
  // A push along x at rest, θ = 0: q̈ = M⁻¹ e₁ of that M.
  Eigen::VectorXd qddot(3);
  planar.CalcAcceleration(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 0, 0), qddot);
  Eigen::Matrix3d M0;
  M0 << m, 0, 0, 0, m, m * d, 0, m * d, I + m * d * d;
  EXPECT_LT((qddot - M0.inverse().col(0)).cwiseAbs().maxCoeff(), 1e-13) << qddot.transpose();

  // Two coaxial pins around the massless ring: the ring's angle moves no inertia, so M is singular, and
  // the dynamics refuses the model naming the joint. The outermost moving link with no mass beyond it is
  // still refused by the loader.
  const std::string coaxial = "<robot name=\"coaxial\"><link name=\"base\"/>" + pin("outer", "continuous", "base", "ring", "0 0 1") +
                              "<link name=\"ring\"/>" + pin("inner", "continuous", "ring", "body", "0 0 1") + body + "</robot>";
  try {
    SimbodyDynamics refused(UrdfModel::FromFile(WriteTemp(coaxial)));
    ADD_FAILURE() << "coaxial pins around a massless link were accepted";
  } catch (const std::invalid_argument& e) {
    // Each pin alone moves the body; turning one against the other moves nothing: both are named.
    EXPECT_THAT(e.what(), AllOf(HasSubstr("the mass matrix is singular at q = 0"),
                                ::testing::AnyOf(HasSubstr("joints moving together as +1 'outer', -1 'inner'"),
                                                 HasSubstr("joints moving together as -1 'outer', +1 'inner'")),
                                HasSubstr("the same motion twice")));
  }
  // Three massless slides in one plane, x, y and a slant along (1, s, 0), carry the body: the slant's
  // motion is undone by −(1, s)/|(1, s)| of x and y, so the null motion's shares are 1 (slant), 1/|(1, s)|
  // (x) and s/|(1, s)| (y). A joint is named when its share exceeds a tenth of the largest: y at s = 0.12
  // (share 0.119), not at s = 0.085 (share 0.0847), where it only takes part in the motion a little. (The
  // two pin the threshold to (0.0847, 0.119).)
  const auto slides = [&](const std::string& slant) {
    return "<robot name=\"slides\"><link name=\"base\"/>" + pin("x", "prismatic", "base", "x_stage", "1 0 0") +
           "<link name=\"x_stage\"/>" + pin("y", "prismatic", "x_stage", "y_stage", "0 1 0") + "<link name=\"y_stage\"/>" +
           pin("slant", "prismatic", "y_stage", "body", slant) + body + "</robot>";
  };
  const auto null_motion_of = [&](const std::string& slant) -> std::string {
    try {
      SimbodyDynamics refused(UrdfModel::FromFile(WriteTemp(slides(slant))));
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "accepted";
  };
  // The eigenvector's sign is arbitrary: the shares are matched without it.
  const std::string three = null_motion_of("1 0.12 0");
  EXPECT_THAT(three, AllOf(HasSubstr("joints moving together as "), HasSubstr("0.993 'x', "), HasSubstr("0.119 'y', "),
                           HasSubstr("1 'slant' move no mass")))
      << three;
  const std::string two = null_motion_of("1 0.085 0");
  EXPECT_THAT(two, AllOf(HasSubstr("joints moving together as "), HasSubstr("0.996 'x', "), HasSubstr("1 'slant' move no mass"),
                         Not(HasSubstr("'y'"))))
      << two;
  const std::string dangling = "<robot name=\"dangling\"><link name=\"base\"/>" + pin("yaw", "continuous", "base", "ring", "0 0 1") +
                               "<link name=\"ring\"/>" + pin("pitch", "revolute", "ring", "tip", "0 1 0") + "<link name=\"tip\"/></robot>";
  std::string path;
  EXPECT_THAT(LoadError<std::invalid_argument>(dangling, &path),
              HasSubstr("link 'ring': field <inertial> is missing (only a link attached by a fixed joint, or one that "
                        "carries a link with a mass, may be massless)"));
  // A long chain of massless frames with the mass at its tip loads, each frame asking once (coaxial pins,
  // so SimbodyDynamics would refuse its singular M: loading is the point here).
  const int frames = 3000;
  std::string chain = "<robot name=\"chain\"><link name=\"l0\"/>";
  for (int i = 1; i <= frames; ++i) {
    chain += pin(fmt::format("j{}", i), "continuous", fmt::format("l{}", i - 1), fmt::format("l{}", i), "0 0 1");
    chain += i < frames ? fmt::format("<link name=\"l{}\"/>", i)
                        : fmt::format(R"(<link name="l{}"><inertial><mass value="1"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>)", i);
  }
  chain += "</robot>";
  EXPECT_EQ(UrdfModel::FromFile(WriteTemp(chain)).num_dofs(), frames);
}

// urdfdom 3.0 passes messages built from the file's text to printf as formats: rpy="0 1%n3 0" wrote through
// a garbage pointer (an ASan SEGV found by fuzz/urdf_fuzzer). The file is refused with urdfdom's diagnosis,
// its '%' shown as '?'; a valid file with '%' in a name loads.
TEST(UrdfLoaderTest, PercentSignsInTheFileAreNeverPrintfFormats) {
  for (const std::string rpy : {"0 1%n3 0", "%s%s%s%s%s%s%s%s", "%n%n%n%n"}) {
    std::string xml = OneJoint().Xml();
    xml.replace(xml.find(R"(rpy="0 0 0")"), 11, "rpy=\"" + rpy + "\"");
    std::string path;
    const std::string message = LoadError<std::invalid_argument>(xml, &path);
    EXPECT_THAT(message, AllOf(HasSubstr(path), HasSubstr("urdfdom says"), HasSubstr("each '%' of the file shown as '?'")))
        << rpy;
  }
  std::string named = OneJoint().Xml();
  for (const std::string name : {"\"hinge\"", "\"arm\""}) {
    for (size_t at = named.find(name); at != std::string::npos; at = named.find(name, at + 1)) named.insert(at + 1, "100%n_");
  }
  const UrdfModel model = UrdfModel::FromFile(WriteTemp(named));
  ASSERT_EQ(model.num_dofs(), 1);
  EXPECT_EQ(model.joints()[0].name, "100%n_hinge");  // the file itself, not the '?' copy made for a diagnosis
}

// urdfdom's diagnosis reaches the handler only through console_bridge's global level: a program that had
// silenced it got "urdfdom says: (no message)".
TEST(UrdfLoaderTest, UrdfdomDiagnosisSurvivesASilencedConsoleBridge) {
  console_bridge::setLogLevel(console_bridge::CONSOLE_BRIDGE_LOG_NONE);
  OneJoint robot;
  robot.extra = "";  // a revolute joint without <limit>: urdfdom's refusal, which it only logs
  std::string path;
  const std::string message = InvalidArgument(robot, &path);
  EXPECT_EQ(console_bridge::getLogLevel(), console_bridge::CONSOLE_BRIDGE_LOG_NONE) << "the program's level is kept";
  console_bridge::setLogLevel(console_bridge::CONSOLE_BRIDGE_LOG_WARN);
  EXPECT_THAT(message, AllOf(HasSubstr("urdfdom says"), HasSubstr("hinge"), HasSubstr("limit")));
  EXPECT_THAT(message, ::testing::Not(HasSubstr("(no message)")));
}

// Simbody keeps the inertia about the link origin: m |c|^2 swamps the central moments when the mass centre
// is far away, and the shift back to the centre then gives a tensor Simbody refuses. That refusal is a
// SimTK exception from realizeTopology naming no link (the urdf fuzzer's abort, CI of stop 9); the loader
// now refuses the link itself.
TEST(UrdfLoaderTest, MassCentreTooFarFromTheLinkOriginIsRefusedNamingTheLink) {
  for (const char* far : {"0.2 2.2e119 0", "0 0 1e170"}) {
    SCOPED_TRACE(far);
    OneJoint robot;
    robot.inertial = fmt::format(R"(<inertial><origin xyz="{}"/><mass value="1"/>
        <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>)",
                                 far);
    std::string path;
    EXPECT_THAT(InvalidArgument(robot, &path),
                AllOf(HasSubstr(path), HasSubstr("link 'arm'"), HasSubstr("<inertial><origin xyz>"),
                      HasSubstr("too far from the link origin"), HasSubstr("Simbody says")));
  }
}

TEST(UrdfLoaderTest, DistantButRepresentableMassCentreLoads) {
  // 1 km out, m |c|^2 = 1e6 against moments of 1e-3: rounding of ~1e-10 stays inside Simbody's slop.
  OneJoint robot;
  robot.inertial = R"(<inertial><origin xyz="1000 0 0"/><mass value="1"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>)";
  const UrdfModel model = UrdfModel::FromString(robot.Xml(), "far.urdf");
  EXPECT_EQ(model.num_dofs(), 1);
}

TEST(UrdfLoaderTest, UnknownJointType) {
  OneJoint robot;
  robot.type = "ball";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path), AllOf(HasSubstr(path), HasSubstr("joint 'hinge'"),
                                                   HasSubstr("field type"), HasSubstr("\"ball\""),
                                                   HasSubstr("unknown joint type")));
}

TEST(UrdfLoaderTest, FloatingAndPlanarJointsAreRefused) {
  for (const std::string type : {"floating", "planar"}) {
    OneJoint robot;
    robot.type = type;
    std::string path;
    EXPECT_THAT(InvalidArgument(robot, &path), AllOf(HasSubstr(path), HasSubstr("joint 'hinge'"),
                                                     HasSubstr("field type"), HasSubstr('"' + type + '"'),
                                                     HasSubstr("not supported")));
  }
}

TEST(UrdfLoaderTest, MimicJointIsRefused) {
  OneJoint robot;
  robot.extra += "<mimic joint=\"other\" multiplier=\"2\"/>";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path), AllOf(HasSubstr(path), HasSubstr("joint 'hinge'"),
                                                   HasSubstr("<mimic joint=\"other\">"), HasSubstr("not supported")));
}

// <dynamics friction> is not modeled, but it is read, so that a program can say the plant leaves it out.
TEST(UrdfLoaderTest, FrictionIsReadAndANegativeOneRefused) {
  OneJoint robot;
  robot.extra = R"(<limit lower="-1" upper="1" effort="1" velocity="1"/><dynamics damping="0.5" friction="0.7"/>)";
  EXPECT_EQ(UrdfModel::FromString(robot.Xml(), "friction.urdf").joints().at(0).friction, 0.7);
  EXPECT_EQ(UrdfModel::FromString(OneJoint().Xml(), "none.urdf").joints().at(0).friction, 0.0);
  robot.extra = R"(<limit lower="-1" upper="1" effort="1" velocity="1"/><dynamics friction="-2"/>)";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path),
              AllOf(HasSubstr(path), HasSubstr("joint 'hinge': field <dynamics friction> is -2, must be >= 0")));
}

TEST(UrdfLoaderTest, NegativeDamping) {
  OneJoint robot;
  robot.extra = "<limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/><dynamics damping=\"-0.5\"/>";
  std::string path;
  EXPECT_THAT(InvalidArgument(robot, &path), AllOf(HasSubstr(path), HasSubstr("joint 'hinge'"),
                                                   HasSubstr("<dynamics damping>"), HasSubstr("-0.5")));
}

// The URDF specification's defaults (lower = upper = 0) would pin a joint whose file leaves a bound out;
// exported files write effort="0" or velocity="0" for "no limit". Both read as no limit, as in Drake and
// ros2_control; a continuous joint has no position limits whatever its <limit> says.
TEST(UrdfLoaderTest, JointLimitsAbsentBoundsAndZerosAreNone) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  struct Case {
    std::string type, limit;
    double lower, upper, velocity, effort;
  };
  for (const Case& c : std::vector<Case>{
           {"revolute", R"(<limit lower="-0.5" upper="2" effort="7" velocity="3"/>)", -0.5, 2, 3, 7},
           {"revolute", R"(<limit upper="2" effort="0" velocity="3"/>)", -kInf, 2, 3, kInf},
           {"prismatic", R"(<limit lower="0" effort="7" velocity="0"/>)", 0, kInf, kInf, 7},
           {"continuous", R"(<limit lower="-1" upper="1" effort="7" velocity="3"/>)", -kInf, kInf, 3, 7},
           {"continuous", "", -kInf, kInf, kInf, kInf},
           // An exporter's placeholder for "no limits" (a code review): read literally it pins the joint.
           {"revolute", R"(<limit lower="0" upper="0" effort="0" velocity="0"/>)", -kInf, kInf, kInf, kInf},
           {"revolute", R"(<limit lower="0" upper="0" effort="2" velocity="0"/>)", 0, 0, kInf, 2},
       }) {
    OneJoint robot;
    robot.type = c.type;
    robot.extra = c.limit;
    const UrdfModel model = UrdfModel::FromString(robot.Xml(), "limits.urdf");
    const UrdfJoint& joint = model.joints().at(0);
    EXPECT_EQ(joint.lower, c.lower) << c.type << " " << c.limit;
    EXPECT_EQ(joint.upper, c.upper) << c.type << " " << c.limit;
    EXPECT_EQ(joint.velocity_limit, c.velocity) << c.type << " " << c.limit;
    EXPECT_EQ(joint.effort_limit, c.effort) << c.type << " " << c.limit;
    const JointLimits limits = model.joint_limits();
    EXPECT_EQ(limits.lower[0], c.lower);
    EXPECT_EQ(limits.effort[0], c.effort);
  }
}

TEST(UrdfLoaderTest, JointLimitsThatCannotBeAreRefusedNamingTheField) {
  struct Case {
    std::string limit, field;
  };
  for (const Case& c : std::vector<Case>{
           {R"(<limit lower="1" upper="0.5" effort="1" velocity="1"/>)", "<limit upper> is 0.5, below <limit lower> 1"},
           {R"(<limit lower="-1" upper="1" effort="-2" velocity="1"/>)", "<limit effort> is -2, must be >= 0"},
           {R"(<limit lower="-1" upper="1" effort="1" velocity="-3"/>)", "<limit velocity> is -3, must be >= 0"},
           {R"(<limit lower="-1" upper="1" effort="abc" velocity="1"/>)", "<limit effort> is \"abc\", not a number"},
       }) {
    OneJoint robot;
    robot.extra = c.limit;
    std::string path;
    EXPECT_THAT(InvalidArgument(robot, &path), AllOf(HasSubstr(path), HasSubstr("joint 'hinge'"), HasSubstr(c.field)))
        << c.limit;
  }
}

// The loader walked the tree by recursion, one call per link: a chain of ~50,000 links overflowed the
// 8 MB main stack (SIGSEGV). It walks with its own stack now. The test loads a 10,000-link chain on a
// thread with a 1 MB stack, which the recursive walk (~170 bytes a level in Release) overflowed too.
TEST(UrdfLoaderTest, DeepChainLoadsWithoutRecursion) {
  constexpr int kLinks = 10000;
  std::string xml = "<robot name=\"deep\"><link name=\"l0\"/>";
  for (int i = 1; i <= kLinks; ++i) {
    xml += fmt::format(R"(<joint name="j{}" type="{}"><parent link="l{}"/><child link="l{}"/>{}</joint>)", i,
                       i == kLinks ? "continuous" : "fixed", i - 1, i, i == kLinks ? "<axis xyz=\"0 0 1\"/>" : "");
    xml += fmt::format(R"(<link name="l{}"><inertial><mass value="0.1"/>)"
                       R"(<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>)",
                       i);
  }
  xml += "</robot>";
  struct Job {
    const std::string* xml;
    int dofs = -1;
    std::string error;
  } job;
  job.xml = &xml;
  pthread_attr_t attributes;
  ASSERT_EQ(pthread_attr_init(&attributes), 0);
  ASSERT_EQ(pthread_attr_setstacksize(&attributes, 1 << 20), 0);
  pthread_t thread;
  ASSERT_EQ(pthread_create(
                &thread, &attributes,
                [](void* arg) -> void* {
                  Job& j = *static_cast<Job*>(arg);
                  try {
                    j.dofs = UrdfModel::FromString(*j.xml, "deep.urdf").num_dofs();
                  } catch (const std::exception& e) {
                    j.error = e.what();
                  }
                  return nullptr;
                },
                &job),
            0);
  ASSERT_EQ(pthread_join(thread, nullptr), 0);
  pthread_attr_destroy(&attributes);
  EXPECT_EQ(job.error, "");
  EXPECT_EQ(job.dofs, 1);
}

TEST(UrdfLoaderTest, ClosedLoopIsRefused) {
  // urdfdom accepts this (the second joint silently re-parents link "c").
  const std::string inertial = R"(<inertial><mass value="1"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>)";
  const std::string xml = fmt::format(R"(<robot name="loop">
      <link name="world"/><link name="b">{0}</link><link name="c">{0}</link>
      <joint name="j_ab" type="fixed"><parent link="world"/><child link="b"/></joint>
      <joint name="j_bc" type="fixed"><parent link="b"/><child link="c"/></joint>
      <joint name="j_ac" type="fixed"><parent link="world"/><child link="c"/></joint></robot>)",
                                      inertial);
  std::string path;
  EXPECT_THAT(LoadError<std::invalid_argument>(xml, &path),
              AllOf(HasSubstr(path), HasSubstr("closed kinematic loop"), HasSubstr("link 'c'"),
                    HasSubstr("joint 'j_bc'"), HasSubstr("joint 'j_ac'")));
}

TEST(UrdfLoaderTest, NonFiniteGravity) {
  try {
    UrdfModel::FromFile(kUrdfDir + "/two_link_arm.urdf", Eigen::Vector3d(0, 0, std::nan("")));
    ADD_FAILURE() << "accepted NaN gravity";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), AllOf(HasSubstr("two_link_arm.urdf"), HasSubstr("gravity"), HasSubstr("nan")));
  }
}

}  // namespace
}  // namespace kappa::models
