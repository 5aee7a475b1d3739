#include "kappa/models/urdf_loader.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <stdexcept>

#include <console_bridge/console.h>
#include <fmt/format.h>
#include <tinyxml.h>
#include <urdf_parser/urdf_parser.h>
#include <utf8.h>

#include "kappa/models/urdf_loader_internal.h"

namespace kappa::models {

namespace {

namespace sb = SimTK;

// urdfdom never throws: it logs its diagnosis through console_bridge and returns nullptr. This handler
// collects the messages so that they end up in the exception instead of on stderr.
class CapturingOutputHandler final : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level < console_bridge::CONSOLE_BRIDGE_LOG_WARN) return;
    if (!messages_.empty()) messages_ += "; ";
    messages_ += text;
  }
  const std::string& messages() const { return messages_; }

 private:
  std::string messages_;
};

// console_bridge's output handler is process-global: parses are serialized so that two threads loading
// URDFs do not steal each other's messages, and the previous handler is always restored.
std::mutex& UrdfdomMutex() {
  static std::mutex mutex;
  return mutex;
}

struct UrdfdomResult {
  urdf::ModelInterfaceSharedPtr model;
  std::string messages;
};

// One urdfdom parse with console_bridge at `level`, its messages captured.
UrdfdomResult ParseAtLevel(const std::string& xml, console_bridge::LogLevel level) {
  CapturingOutputHandler handler;
  console_bridge::useOutputHandler(&handler);
  // The handler sees only what passes the global level: a program that silenced console_bridge
  // (CONSOLE_BRIDGE_LOG_NONE) got "urdfdom says: (no message)". The level is the program's again after.
  struct Restore {
    console_bridge::LogLevel level = console_bridge::getLogLevel();
    ~Restore() {
      console_bridge::setLogLevel(level);
      console_bridge::restorePreviousOutputHandler();
    }
  } restore;
  console_bridge::setLogLevel(level);
  UrdfdomResult result;
  result.model = urdf::parseURDF(xml);
  result.messages = handler.messages();
  return result;
}

// urdfdom 3.0 builds its messages from the file's text and hands them to console_bridge as printf formats:
// rpy="0 1%n3 0" made vsnprintf write through a garbage pointer (found by fuzz/urdf_fuzzer). console_bridge
// formats a message only if its level passes, so a text holding '%' is parsed with logging off; if urdfdom
// refuses it, a copy with each '%' as '?' is parsed for the messages alone.
UrdfdomResult ParseWithUrdfdom(const std::string& xml) {
  std::lock_guard<std::mutex> lock(UrdfdomMutex());
  if (xml.find('%') == std::string::npos) return ParseAtLevel(xml, console_bridge::CONSOLE_BRIDGE_LOG_WARN);
  UrdfdomResult result = ParseAtLevel(xml, console_bridge::CONSOLE_BRIDGE_LOG_NONE);
  if (!result.model) {
    std::string shown = xml;
    std::replace(shown.begin(), shown.end(), '%', '?');
    result.messages = ParseAtLevel(shown, console_bridge::CONSOLE_BRIDGE_LOG_WARN).messages;
    if (!result.messages.empty()) result.messages += " (each '%' of the file shown as '?')";
  }
  return result;
}

// TinyXML 2.6.2, which both urdfdom and this loader parse with, steps over a multi-byte UTF-8 sequence by
// its lead byte's length without looking for the end of the text: a lead byte in the last bytes of a
// document that declares itself UTF-8 makes it read past the buffer (found by fuzz/urdf_fuzzer, and
// reproduced with a guard page). So the bytes are checked here, before any XML parser sees them: the text
// must be well-formed UTF-8 (utfcpp's check: no stray or truncated sequences, overlong forms or
// surrogates) with no NUL byte. The error gives the line, the column and the byte.
void CheckText(const std::string& source, const std::string& xml) {
  const auto position = [&](std::string::const_iterator at) {
    int line = 1;
    int column = 1;
    for (auto it = xml.begin(); it != at; ++it) {
      if (*it == '\n') {
        ++line;
        column = 1;
      } else if ((static_cast<unsigned char>(*it) & 0xC0) != 0x80) {
        ++column;  // continuation bytes belong to the character before them
      }
    }
    return fmt::format("line {}, column {} (byte offset {})", line, column, at - xml.begin());
  };
  const auto nul = std::find(xml.begin(), xml.end(), '\0');
  const auto invalid = utf8::find_invalid(xml.begin(), nul);
  if (invalid != nul) {
    throw std::invalid_argument(fmt::format("URDF '{}': byte 0x{:02X} at {} is not valid UTF-8; a URDF file must be UTF-8 text",
                                            source, static_cast<unsigned char>(*invalid), position(invalid)));
  }
  if (nul != xml.end()) {
    throw std::invalid_argument(
        fmt::format("URDF '{}': NUL byte at {}; a URDF file must be text", source, position(nul)));
  }
}

// The checks below read the XML text themselves where urdfdom is silent or lossy: it reads mass="abc" as
// 0, accepts a link that is the child of two joints, and sorts child joints by name.
class Checker {
 public:
  explicit Checker(std::string source) : source_(std::move(source)) {}

  [[noreturn]] void Fail(const std::string& what) const {
    throw std::invalid_argument(fmt::format("URDF '{}': {}", source_, what));
  }

  // Parses a whole attribute as one decimal number (white space around it allowed, a leading '+' too);
  // returns false if it is not one. std::from_chars, not strtod: it ignores the C locale (a program that
  // set LC_NUMERIC to a decimal-comma locale would read "0.5" as 0) and it refuses hexadecimal ("0x10"
  // read as 16 kg), as urdfdom does for the fields it parses. "nan" and "inf" count as numbers here so
  // that the caller can say "not finite" instead of "not a number".
  static bool ParseNumber(const std::string& text, double* value) {
    const char* begin = text.data();
    const char* const end = text.data() + text.size();
    const auto space = [](char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; };
    while (begin != end && space(*begin)) ++begin;
    if (begin != end && *begin == '+' && begin + 1 != end && *(begin + 1) != '-' && *(begin + 1) != '+') ++begin;
    const std::from_chars_result read = std::from_chars(begin, end, *value);
    if (read.ec == std::errc::invalid_argument) return false;
    if (read.ec == std::errc::result_out_of_range) {
      // from_chars leaves the value alone out of range; strtod's answers, which the messages rely on:
      // "1e999" overflows to inf (not finite), "1e-999" underflows to 0.
      *value = std::strtod(std::string(begin, read.ptr).c_str(), nullptr);
    }
    const char* rest = read.ptr;
    while (rest != end && space(*rest)) ++rest;
    return rest == end;
  }

  static bool ParseVector3(const std::string& text, Eigen::Vector3d* v) {
    std::istringstream in(text);
    std::string token;
    int count = 0;
    while (in >> token) {
      if (count == 3 || !ParseNumber(token, &(*v)[count])) return false;
      ++count;
    }
    return count == 3;
  }

  // Reads attribute `attribute` of `element` (a child of the link or joint `owner`) as a number.
  double Number(const TiXmlElement& element, const char* attribute, const std::string& owner_kind,
                const std::string& owner, const std::string& field) const {
    const char* text = element.Attribute(attribute);
    if (text == nullptr) Fail(fmt::format("{} '{}': field {} is missing", owner_kind, owner, field));
    double value = 0;
    if (!ParseNumber(text, &value)) {
      Fail(fmt::format("{} '{}': field {} is \"{}\", not a number", owner_kind, owner, field, text));
    }
    if (!std::isfinite(value)) {
      Fail(fmt::format("{} '{}': field {} is {}, not finite", owner_kind, owner, field, text));
    }
    return value;
  }

  // Reads a "x y z" attribute; `fallback` if it is absent.
  Eigen::Vector3d Vector(const TiXmlElement& element, const char* attribute, const Eigen::Vector3d& fallback,
                         const std::string& owner_kind, const std::string& owner, const std::string& field) const {
    const char* text = element.Attribute(attribute);
    if (text == nullptr) return fallback;
    Eigen::Vector3d v;
    if (!ParseVector3(text, &v)) {
      Fail(fmt::format("{} '{}': field {} is \"{}\", not three numbers", owner_kind, owner, field, text));
    }
    if (!v.allFinite()) {
      Fail(fmt::format("{} '{}': field {} is \"{}\", not finite", owner_kind, owner, field, text));
    }
    return v;
  }

 private:
  std::string source_;
};

struct RawInertial {
  double mass = 0;
  Eigen::Vector3d com = Eigen::Vector3d::Zero();  // in the link frame
  Eigen::Vector3d rpy = Eigen::Vector3d::Zero();  // of the inertial frame in the link frame
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();  // about the mass centre, in the inertial frame
};

struct RawLink {
  std::string name;
  const TiXmlElement* inertial = nullptr;  // read when the link becomes a body: the root's never is
};

// A movable joint's public fields (UrdfJoint: name, type, damping, friction, limits) and what building it needs.
struct RawJoint : UrdfJoint {
  std::string parent;
  std::string child;
  bool has_axis = false;
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();  // URDF's default
};

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// `attribute` of a joint's `element` as a number, `absent` if it is not there; refused naming `field` if it is
// not a finite number or, when `non_negative`, below 0 (`note` then follows the message).
double JointNumber(const Checker& check, const TiXmlElement& element, const char* attribute, const RawJoint& joint,
                   const std::string& field, double absent, bool non_negative, const char* note = "") {
  const char* text = element.Attribute(attribute);
  if (text == nullptr) return absent;
  const double value = check.Number(element, attribute, "joint", joint.name, field);
  if (non_negative && value < 0) {
    check.Fail(fmt::format("joint '{}': field {} is {}, must be >= 0{}", joint.name, field, text, note));
  }
  return value;
}

// A joint's <limit> (see UrdfJoint): absent bounds are none; a continuous joint has no position limits.
void ReadLimit(const Checker& check, const TiXmlElement& limit, RawJoint* joint) {
  const auto read = [&](const char* attribute, double absent, bool non_negative) {
    return JointNumber(check, limit, attribute, *joint, fmt::format("<limit {}>", attribute), absent, non_negative,
                       " (0: no limit)");
  };
  const double lower = read("lower", -kInfinity, false), upper = read("upper", kInfinity, false);
  const double velocity = read("velocity", 0, true), effort = read("effort", 0, true);
  // Exporters (SolidWorks') write <limit lower="0" upper="0" effort="0" velocity="0"/> for "no limits": read
  // literally it pins the joint, and every run of it would be reported out of range. (A bound the file
  // leaves out reads as infinite: given ones are finite.)
  if ((lower == 0 || lower == -kInfinity) && (upper == 0 || upper == kInfinity) && velocity == 0 && effort == 0) return;
  if (joint->type != "continuous") {
    if (lower > upper) {
      check.Fail(fmt::format("joint '{}': field <limit upper> is {}, below <limit lower> {}", joint->name,
                             limit.Attribute("upper"), limit.Attribute("lower")));
    }
    joint->lower = lower;
    joint->upper = upper;
  }
  if (velocity > 0) joint->velocity_limit = velocity;
  if (effort > 0) joint->effort_limit = effort;
}

struct RawRobot {
  std::vector<RawLink> links;    // document order
  std::vector<RawJoint> joints;  // document order
};

const char* const kInertiaFields[6] = {"ixx", "ixy", "ixz", "iyy", "iyz", "izz"};

// `massless_allowed` (a link attached by a fixed joint, or a moving one that carries a link with a mass): a
// mass of 0 with a zero tensor is the massless frame that omitting <inertial> gives.
RawInertial ReadInertial(const Checker& check, const TiXmlElement& inertial, const std::string& link,
                         bool massless_allowed) {
  RawInertial out;
  if (const TiXmlElement* origin = inertial.FirstChildElement("origin")) {
    out.com = check.Vector(*origin, "xyz", Eigen::Vector3d::Zero(), "link", link, "<inertial><origin xyz>");
    out.rpy = check.Vector(*origin, "rpy", Eigen::Vector3d::Zero(), "link", link, "<inertial><origin rpy>");
  }
  const TiXmlElement* mass = inertial.FirstChildElement("mass");
  if (mass == nullptr) check.Fail(fmt::format("link '{}': field <inertial><mass> is missing", link));
  out.mass = check.Number(*mass, "value", "link", link, "<inertial><mass value>");
  if (massless_allowed && out.mass == 0) {
    if (const TiXmlElement* inertia = inertial.FirstChildElement("inertia")) {
      for (const char* field : kInertiaFields) {
        const double value = check.Number(*inertia, field, "link", link, fmt::format("<inertial><inertia {}>", field));
        if (value != 0) {
          check.Fail(fmt::format("link '{}': field <inertial><inertia {}> is {} with a mass of 0: a massless link "
                                 "has no inertia",
                                 link, field, value));
        }
      }
    }
    return out;
  }
  if (!(out.mass > 0)) {
    check.Fail(fmt::format("link '{}': field <inertial><mass value> is {}, must be > 0 kg", link, out.mass));
  }
  if (!std::isnormal(out.mass)) {
    check.Fail(fmt::format("link '{}': field <inertial><mass value> is {} kg, a subnormal number (below {}): too "
                           "small to compute with",
                           link, out.mass, std::numeric_limits<double>::min()));
  }
  const TiXmlElement* inertia = inertial.FirstChildElement("inertia");
  if (inertia == nullptr) check.Fail(fmt::format("link '{}': field <inertial><inertia> is missing", link));
  double i[6];
  for (int k = 0; k < 6; ++k) {
    i[k] = check.Number(*inertia, kInertiaFields[k], "link", link,
                        fmt::format("<inertial><inertia {}>", kInertiaFields[k]));
  }
  out.inertia << i[0], i[1], i[2], i[1], i[3], i[4], i[2], i[4], i[5];

  // A rigid body's central inertia has principal moments λ ≥ 0 with λa + λb ≥ λc for every ordering
  // (Simbody refuses anything else, without saying which body). The tolerance absorbs rounding in files
  // that state a thin rod or a flat plate exactly. It is relative to the tensor: an absolute floor of
  // 1e-9 kg m^2 passed a 1 g part whose moment about one axis was −3e-10.
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(out.inertia);
  const Eigen::Vector3d lambda = eig.eigenvalues();  // ascending
  const double tol = 1e-9 * lambda.cwiseAbs().maxCoeff();
  const std::string tensor = fmt::format("ixx={} ixy={} ixz={} iyy={} iyz={} izz={}", i[0], i[1], i[2], i[3], i[4],
                                         i[5]);
  if (lambda[0] < -tol) {
    check.Fail(fmt::format(
        "link '{}': field <inertial><inertia> is not physical: not positive semi-definite (principal moments "
        "{}, {}, {} kg m^2) for {}",
        link, lambda[0], lambda[1], lambda[2], tensor));
  }
  if (lambda[0] + lambda[1] < lambda[2] - tol) {
    check.Fail(fmt::format(
        "link '{}': field <inertial><inertia> is not physical: principal moments {}, {}, {} kg m^2 violate the "
        "triangle inequality ({} + {} < {}) for {}",
        link, lambda[0], lambda[1], lambda[2], lambda[0], lambda[1], lambda[2], tensor));
  }
  return out;
}

RawRobot ReadRaw(const Checker& check, const TiXmlElement& robot) {
  RawRobot raw;
  for (const TiXmlElement* e = robot.FirstChildElement("link"); e; e = e->NextSiblingElement("link")) {
    RawLink link;
    const char* name = e->Attribute("name");
    if (name == nullptr) check.Fail("a <link> has no name");
    link.name = name;
    link.inertial = e->FirstChildElement("inertial");
    raw.links.push_back(std::move(link));
  }
  std::map<std::string, std::string> parent_joint_of;
  for (const TiXmlElement* e = robot.FirstChildElement("joint"); e; e = e->NextSiblingElement("joint")) {
    RawJoint joint;
    const char* name = e->Attribute("name");
    if (name == nullptr) check.Fail("a <joint> has no name");
    joint.name = name;
    const char* type = e->Attribute("type");
    if (type == nullptr) check.Fail(fmt::format("joint '{}': field type is missing", joint.name));
    joint.type = type;
    if (joint.type == "floating" || joint.type == "planar") {
      check.Fail(fmt::format(
          "joint '{}': field type is \"{}\", which is not supported (a fixed-base manipulator uses revolute, "
          "continuous, prismatic or fixed joints)",
          joint.name, joint.type));
    }
    if (joint.type != "revolute" && joint.type != "continuous" && joint.type != "prismatic" &&
        joint.type != "fixed") {
      check.Fail(fmt::format(
          "joint '{}': field type is \"{}\", an unknown joint type (supported: revolute, continuous, prismatic, "
          "fixed)",
          joint.name, joint.type));
    }
    if (const TiXmlElement* mimic = e->FirstChildElement("mimic")) {
      const char* of = mimic->Attribute("joint");
      check.Fail(fmt::format("joint '{}': field <mimic joint=\"{}\"> is not supported (mimic joints are constraints)",
                             joint.name, of ? of : ""));
    }
    const TiXmlElement* parent = e->FirstChildElement("parent");
    const TiXmlElement* child = e->FirstChildElement("child");
    if (parent == nullptr || parent->Attribute("link") == nullptr) {
      check.Fail(fmt::format("joint '{}': field <parent link> is missing", joint.name));
    }
    if (child == nullptr || child->Attribute("link") == nullptr) {
      check.Fail(fmt::format("joint '{}': field <child link> is missing", joint.name));
    }
    joint.parent = parent->Attribute("link");
    joint.child = child->Attribute("link");
    if (joint.parent == joint.child) {
      check.Fail(fmt::format("closed kinematic loop: joint '{}' has link '{}' as both parent and child", joint.name,
                             joint.child));
    }
    const auto [it, inserted] = parent_joint_of.emplace(joint.child, joint.name);
    if (!inserted) {
      check.Fail(fmt::format(
          "closed kinematic loop: link '{}' is the child of both joint '{}' and joint '{}' (a tree gives each link "
          "one parent joint)",
          joint.child, it->second, joint.name));
    }
    if (joint.type != "fixed") {
      if (const TiXmlElement* axis = e->FirstChildElement("axis")) {
        joint.has_axis = true;
        joint.axis = check.Vector(*axis, "xyz", Eigen::Vector3d::UnitX(), "joint", joint.name, "<axis xyz>");
        // Any nonzero finite vector is a direction. Scaled by its largest entry first: the norm of
        // (1e200, 0, 0) overflows to inf and that of (1e-13, 0, 0) looked like zero, and Simbody's own
        // normalization of the former gave a zero axis and NaN rotations.
        const double largest = joint.axis.cwiseAbs().maxCoeff();
        if (largest == 0) {
          check.Fail(fmt::format("joint '{}': field <axis xyz> is \"{}\", a zero vector (need a direction)",
                                 joint.name, axis->Attribute("xyz")));
        }
        joint.axis /= largest;
        joint.axis.normalize();
      }
      if (const TiXmlElement* limit = e->FirstChildElement("limit")) ReadLimit(check, *limit, &joint);
      if (const TiXmlElement* dynamics = e->FirstChildElement("dynamics")) {
        joint.damping = JointNumber(check, *dynamics, "damping", joint, "<dynamics damping>", 0, true);
        joint.friction = JointNumber(check, *dynamics, "friction", joint, "<dynamics friction>", 0, true);
      }
    }
    raw.joints.push_back(std::move(joint));
  }
  // Every link has at most one parent joint; following parents from any link must reach a root. A cycle
  // (a -> b -> a) has none, and urdfdom, whose links own their children through shared_ptr, would leak it.
  std::map<std::string, const RawJoint*> joint_above;
  for (const RawJoint& joint : raw.joints) joint_above[joint.child] = &joint;
  enum class Walk { kOnPath = 1, kReachesRoot = 2 };
  std::map<std::string, Walk> walked;
  for (const RawJoint& start : raw.joints) {
    std::vector<std::string> path;
    for (std::string link = start.child;;) {
      const auto [it, fresh] = walked.emplace(link, Walk::kOnPath);
      if (!fresh && it->second == Walk::kReachesRoot) break;
      if (!fresh) {
        check.Fail(fmt::format("closed kinematic loop: link '{}' is its own ancestor (through joint '{}')", link,
                               joint_above.at(link)->name));
      }
      path.push_back(link);
      const auto above = joint_above.find(link);
      if (above == joint_above.end()) break;
      link = above->second->parent;
    }
    for (const std::string& link : path) walked[link] = Walk::kReachesRoot;
  }
  return raw;
}

sb::Vec3 ToVec3(const Eigen::Vector3d& v) { return sb::Vec3(v.x(), v.y(), v.z()); }

sb::Rotation ToRotation(const urdf::Rotation& r) {
  // urdfdom stores (x, y, z, w); Simbody's Quaternion takes (w, x, y, z).
  return sb::Rotation(sb::Quaternion(r.w, r.x, r.y, r.z));
}

sb::Transform ToTransform(const urdf::Pose& pose) {
  return sb::Transform(ToRotation(pose.rotation), sb::Vec3(pose.position.x, pose.position.y, pose.position.z));
}

// Simbody keeps a body's inertia about the body origin and shifts it back to the mass centre when the
// multibody system is built, refusing a result that is no longer a physical inertia. A mass centre far from
// the link origin (m |c|^2 swamping the central moments) loses the central inertia to rounding on that
// round trip. Simbody's refusal is a SimTK exception thrown from realizeTopology that names no body; the
// same round trip is made here, per link, so the error names the link and its <inertial><origin xyz>.
sb::MassProperties ToMassProperties(const Checker& check, const std::string& link, const RawInertial& in) {
  urdf::Rotation r;
  r.setFromRPY(in.rpy.x(), in.rpy.y(), in.rpy.z());
  const sb::Rotation R_LI = ToRotation(r);  // inertial frame I in link frame L
  sb::Mat33 I_I;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) I_I(a, b) = in.inertia(a, b);
  const sb::Mat33 I_L = R_LI * I_I * ~R_LI;
  // Symmetrize exactly: the rotation leaves rounding-level asymmetry that Inertia would reject. Simbody's
  // own refusal of the rotated tensor (outside any try, it named no link) is the loader's check's safety net.
  sb::Inertia central;
  try {
    central = sb::Inertia(sb::Vec3(I_L(0, 0), I_L(1, 1), I_L(2, 2)),
                          sb::Vec3(0.5 * (I_L(0, 1) + I_L(1, 0)), 0.5 * (I_L(0, 2) + I_L(2, 0)),
                                   0.5 * (I_L(1, 2) + I_L(2, 1))));
  } catch (const std::exception& e) {
    check.Fail(fmt::format("link '{}': field <inertial><inertia> turned by <inertial><origin rpy> is not a physical "
                           "inertia; Simbody says: {}",
                           link, internal::OneLine(e.what())));
  }
  const sb::Vec3 com = ToVec3(in.com);
  try {
    const sb::MassProperties mass(in.mass, com, central.shiftFromMassCenter(-com, in.mass));
    (void)mass.calcCentralInertia();
    return mass;
  } catch (const std::exception& e) {
    check.Fail(fmt::format(
        "link '{}': field <inertial><origin xyz> is ({}, {}, {}) m: the mass centre is too far from the link "
        "origin for this mass ({} kg): m |c|^2 = {} kg m^2 swamps the central inertia (ixx={} iyy={} izz={} "
        "kg m^2) on its shift to the link origin and back; Simbody says: {}",
        link, in.com.x(), in.com.y(), in.com.z(), in.mass, in.mass * in.com.squaredNorm(), in.inertia(0, 0),
        in.inertia(1, 1), in.inertia(2, 2), internal::OneLine(e.what())));
  }
}

class Builder {
 public:
  Builder(const Checker& check, const RawRobot& raw, const urdf::ModelInterface& model, UrdfModel::Impl& impl)
      : check_(check), raw_(raw), model_(model), impl_(impl) {
    for (const RawLink& link : raw_.links) links_[link.name] = &link;
    for (const RawJoint& joint : raw_.joints) children_[joint.parent].push_back(&joint);
  }

  void Build() {
    const urdf::LinkConstSharedPtr root = model_.getRoot();
    if (!root) check_.Fail("no root link");
    std::size_t reached = 1;
    AddChildren(root->name, impl_.matter.Ground(), &reached);
    if (reached != raw_.links.size()) {
      for (const RawLink& link : raw_.links) {
        if (!visited_.count(link.name) && link.name != root->name) {
          check_.Fail(fmt::format("closed kinematic loop: link '{}' cannot be reached from the root link '{}'",
                                  link.name, root->name));
        }
      }
    }
  }

 private:
  // Depth first, each link's joints in document order (the coordinates' order), with an explicit stack:
  // recursion overflowed the call stack on a chain of ~50,000 links.
  void AddChildren(const std::string& root_name, sb::MobilizedBody& root, std::size_t* reached) {
    struct Frame {
      sb::MobilizedBody body;
      const std::vector<const RawJoint*>* joints;
      std::size_t next;
    };
    std::vector<Frame> stack;
    const auto push = [&](const std::string& link, const sb::MobilizedBody& body) {
      const auto it = children_.find(link);
      if (it != children_.end()) stack.push_back(Frame{body, &it->second, 0});
    };
    push(root_name, root);
    while (!stack.empty()) {
      Frame& top = stack.back();
      if (top.next == top.joints->size()) {
        stack.pop_back();
        continue;
      }
      const RawJoint& joint = *(*top.joints)[top.next++];
      visited_.insert(joint.child);
      ++*reached;
      sb::MobilizedBody body = AddJoint(joint, top.body);  // may grow `stack` below: `top` is not used after
      push(joint.child, body);
    }
  }

  sb::MobilizedBody AddJoint(const RawJoint& joint, sb::MobilizedBody& parent) {
    const urdf::JointConstSharedPtr parsed = model_.getJoint(joint.name);
    if (!parsed) check_.Fail(fmt::format("joint '{}' was not read by urdfdom", joint.name));
    const auto link_it = links_.find(joint.child);
    if (link_it == links_.end()) {
      check_.Fail(fmt::format("joint '{}': field <child link> names link '{}', which does not exist", joint.name,
                              joint.child));
    }
    const RawLink& link = *link_it->second;
    const bool fixed = joint.type == "fixed";
    // A moving link may itself be massless when a link it carries has a mass: welded to it (a CAD export's
    // bare joint frame with the part fixed to it), or further out through moving joints (the intermediate
    // frames of a gimbal, or of x-y-yaw joints chained to give a planar base). Simbody's articulated-body
    // recursion then inverts each joint's inertia as felt through the links outboard of it; where that
    // vanishes (two coaxial pins around a massless link) M(q) is singular, which SimbodyDynamics refuses at
    // q = 0 naming the joint.
    const bool massless_allowed = fixed || CarriedLinkHasMass(link.name);
    if (link.inertial == nullptr && !massless_allowed) {
      check_.Fail(fmt::format(
          "link '{}': field <inertial> is missing (only a link attached by a fixed joint, or one that carries a "
          "link with a mass, may be massless)",
          link.name));
    }
    // urdfdom reads the first <inertial> and drops the rest without a word: which one the author meant is
    // unknowable.
    if (link.inertial != nullptr && link.inertial->NextSiblingElement("inertial") != nullptr) {
      check_.Fail(fmt::format("link '{}': field <inertial> is given more than once (a link has one)", link.name));
    }
    const RawInertial inertial =
        link.inertial != nullptr ? ReadInertial(check_, *link.inertial, link.name, massless_allowed) : RawInertial{};
    const sb::MassProperties mass = inertial.mass > 0 ? ToMassProperties(check_, link.name, inertial)
                                                      : sb::MassProperties(0, sb::Vec3(0), sb::Inertia(0));
    const sb::Body::Rigid body(mass);
    const sb::Transform X_PJ = ToTransform(parsed->parent_to_joint_origin_transform);

    if (joint.type == "fixed") return sb::MobilizedBody::Weld(parent, X_PJ, body, sb::Transform());

    const sb::UnitVec3 axis(ToVec3(joint.axis));
    sb::MobilizedBody mobod;
    if (joint.type == "prismatic") {
      // A Slider translates along the common X of its inboard and outboard frames.
      const sb::Transform X_JM(sb::Rotation(axis, sb::XAxis));
      mobod = sb::MobilizedBody::Slider(parent, X_PJ * X_JM, body, X_JM);
    } else {
      // A Pin turns about the common Z of its inboard and outboard frames.
      const sb::Transform X_JM(sb::Rotation(axis, sb::ZAxis));
      mobod = sb::MobilizedBody::Pin(parent, X_PJ * X_JM, body, X_JM);
    }
    impl_.joint_bodies.push_back(mobod.getMobilizedBodyIndex());
    impl_.joints.push_back(joint);  // its UrdfJoint part
    if (joint.damping > 0) {
      sb::Force::MobilityLinearDamper(impl_.forces, mobod, sb::MobilizerUIndex(0), joint.damping);
      impl_.has_dampers = true;
    }
    return mobod;
  }

  // True when a link outboard of `link` (its children through any joints, at any depth) states a mass > 0,
  // read with the checks that adding that link applies anyway. Remembered per link, so that a chain of
  // massless frames is walked once, not once per frame; with a stack of its own, as the tree is built, so
  // that a deep chain cannot exhaust the call stack.
  bool CarriedLinkHasMass(const std::string& link) const {
    if (const auto known = carries_mass_.find(link); known != carries_mass_.end()) return known->second;
    struct Frame {
      const std::string* link;
      std::size_t next;
    };
    carries_mass_[link] = false;
    std::vector<Frame> stack{{&link, 0}};
    while (!stack.empty()) {
      const std::string& name = *stack.back().link;
      const auto it = children_.find(name);
      const std::size_t count = it == children_.end() ? 0 : it->second.size();
      if (stack.back().next < count && !carries_mass_[name]) {
        const RawJoint* joint = it->second[stack.back().next++];
        const auto child = links_.find(joint->child);
        if (child == links_.end()) continue;  // refused when the joint is added
        if (StatesMass(*child->second)) {
          carries_mass_[name] = true;
          continue;
        }
        if (const auto known = carries_mass_.find(joint->child); known != carries_mass_.end()) {
          if (known->second) carries_mass_[name] = true;
          continue;  // answered, or on the path (a loop, refused before the tree is built)
        }
        carries_mass_[joint->child] = false;
        stack.push_back({&joint->child, 0});
        continue;
      }
      const bool found = carries_mass_[name];
      stack.pop_back();
      if (found && !stack.empty()) carries_mass_[*stack.back().link] = true;
    }
    return carries_mass_[link];
  }

  bool StatesMass(const RawLink& link) const {
    if (const TiXmlElement* inertial = link.inertial) {
      if (const TiXmlElement* mass = inertial->FirstChildElement("mass")) {
        return check_.Number(*mass, "value", "link", link.name, "<inertial><mass value>") > 0;
      }
    }
    return false;
  }

  const Checker& check_;
  const RawRobot& raw_;
  const urdf::ModelInterface& model_;
  UrdfModel::Impl& impl_;
  std::map<std::string, const RawLink*> links_;
  std::map<std::string, std::vector<const RawJoint*>> children_;  // document order
  std::set<std::string> visited_;
  mutable std::map<std::string, bool> carries_mass_;  // CarriedLinkHasMass's answers
};

}  // namespace

UrdfModel::UrdfModel(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}

UrdfModel UrdfModel::FromFile(const std::string& path, const Eigen::Vector3d& gravity) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    // A relative path is the working directory's: name it (a program run from elsewhere than the folder the
    // path was written for is the usual cause).
    std::string where;
    if (std::filesystem::path(path).is_relative()) {
      const std::filesystem::path cwd = std::filesystem::current_path(ec);
      where = ec ? " (a relative path, and the working directory cannot be read)"
                 : fmt::format(" in the working directory '{}'", cwd.string());
    }
    throw std::runtime_error(fmt::format("URDF file '{}': no such file{}", path, where));
  }
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw std::runtime_error(fmt::format("URDF file '{}': not a regular file", path));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("URDF file '{}': cannot open it: {}", path, std::strerror(errno)));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw std::runtime_error(fmt::format("URDF file '{}': read error: {}", path, std::strerror(errno)));
  return FromString(text.str(), path, gravity);
}

UrdfModel UrdfModel::FromString(const std::string& urdf_xml, const std::string& source_name,
                                const Eigen::Vector3d& gravity) {
  const Checker check(source_name);
  if (!gravity.allFinite()) {
    throw std::invalid_argument(fmt::format("URDF '{}': gravity ({}, {}, {}) m/s^2 is not finite", source_name,
                                            gravity.x(), gravity.y(), gravity.z()));
  }
  CheckText(source_name, urdf_xml);
  TiXmlDocument doc;
  doc.Parse(urdf_xml.c_str());
  const TiXmlElement* robot = doc.Error() ? nullptr : doc.FirstChildElement("robot");
  // The file's own checks speak first: they name the field, where urdfdom often does not, and they refuse
  // the joint cycles urdfdom would leak.
  RawRobot raw;
  if (robot != nullptr) raw = ReadRaw(check, *robot);
  const UrdfdomResult parsed = ParseWithUrdfdom(urdf_xml);
  if (robot == nullptr || !parsed.model) {
    std::string xml_error;
    if (doc.Error()) {
      // TinyXML gives no position (row 0) for an error at the end of the text, such as a file cut short, and
      // none for a text with no element at all, which is not XML ("not xml" was asked if it was cut short).
      xml_error = doc.ErrorId() == TiXmlBase::TIXML_ERROR_DOCUMENT_EMPTY
                      ? fmt::format(" (XML error: {}: no element in the text; is it an XML file?)", doc.ErrorDesc())
                  : doc.ErrorRow() > 0 ? fmt::format(" (XML error at line {}, column {}: {})", doc.ErrorRow(),
                                                     doc.ErrorCol(), doc.ErrorDesc())
                                     : fmt::format(" (XML error at the end of the text: {}; is the file cut short?)",
                                                   doc.ErrorDesc());
    }
    check.Fail(fmt::format("not a valid URDF: urdfdom says: {}{}",
                           parsed.messages.empty() ? "(no message)" : parsed.messages, xml_error));
  }
  auto impl = std::make_shared<Impl>();
  impl->robot_name = parsed.model->getName();
  impl->source = source_name;
  impl->gravity_vector = gravity;
  try {
    Builder(check, raw, *parsed.model, *impl).Build();
    impl->gravity = sb::Force::Gravity(impl->forces, impl->matter, ToVec3(gravity));
    impl->applied_forces = sb::Force::DiscreteForces(impl->forces, impl->matter);
    impl->system.realizeTopology();
  } catch (const std::invalid_argument&) {
    throw;
  } catch (const std::exception& e) {
    // The checks above are meant to leave Simbody nothing to refuse; should it refuse anyway, its
    // exception (SimTK::Exception::Base, not one of the loader's documented types) becomes a bad-URDF error.
    check.Fail(fmt::format("Simbody refused the multibody system built from it: {}", internal::OneLine(e.what())));
  }
  for (std::size_t i = 0; i < impl->joint_bodies.size(); ++i) {
    const sb::MobilizedBody& mobod = impl->matter.getMobilizedBody(impl->joint_bodies[i]);
    const sb::State& s = impl->system.getDefaultState();
    if (mobod.getFirstQIndex(s) != static_cast<int>(i) || mobod.getFirstUIndex(s) != static_cast<int>(i)) {
      throw std::logic_error(fmt::format("URDF '{}': joint '{}' did not get coordinate {}", source_name,
                                         impl->joints[i].name, i));
    }
  }
  return UrdfModel(std::move(impl));
}

const std::string& UrdfModel::robot_name() const { return impl_->robot_name; }
const std::string& UrdfModel::source() const { return impl_->source; }
int UrdfModel::num_dofs() const { return static_cast<int>(impl_->joints.size()); }
const std::vector<UrdfJoint>& UrdfModel::joints() const { return impl_->joints; }
const Eigen::Vector3d& UrdfModel::gravity() const { return impl_->gravity_vector; }

UrdfModel UrdfModel::WithFrictionVelocity(double v) const {
  if (!(v > 0) || !std::isfinite(v)) {
    throw std::invalid_argument(fmt::format(
        "URDF '{}': the friction velocity v_s = {} must be > 0 and finite (Coulomb friction is applied as "
        "-F tanh(qdot / v_s))",
        source(), v));
  }
  for (const UrdfJoint& joint : joints()) {
    if (!std::isfinite(joint.friction / v)) {
      throw std::invalid_argument(fmt::format(
          "URDF '{}': the friction velocity v_s = {} is too small: joint '{}''s <dynamics friction> {} / v_s "
          "overflows",
          source(), v, joint.name, joint.friction));
    }
  }
  UrdfModel copy = *this;
  copy.friction_velocity_ = v;
  return copy;
}

UrdfModel UrdfModel::WithJointStops(double stiffness, double dissipation) const {
  for (const auto& [name, value] : {std::pair{"stiffness", stiffness}, {"dissipation", dissipation}}) {
    if (!(value >= 0) || !std::isfinite(value)) {
      throw std::invalid_argument(
          fmt::format("URDF '{}': the joint stops' {} {} must be >= 0 and finite", source(), name, value));
    }
  }
  UrdfModel copy = *this;
  copy.stop_stiffness_ = stiffness;
  copy.stop_dissipation_ = dissipation;
  return copy;
}

JointLimits UrdfModel::joint_limits() const {
  const int n = num_dofs();
  JointLimits limits{Eigen::VectorXd(n), Eigen::VectorXd(n), Eigen::VectorXd(n), Eigen::VectorXd(n)};
  for (int i = 0; i < n; ++i) {
    const UrdfJoint& joint = impl_->joints[i];
    limits.lower[i] = joint.lower;
    limits.upper[i] = joint.upper;
    limits.velocity[i] = joint.velocity_limit;
    limits.effort[i] = joint.effort_limit;
  }
  return limits;
}

std::vector<std::string> UrdfModel::joint_names() const {
  std::vector<std::string> names;
  names.reserve(impl_->joints.size());
  for (const UrdfJoint& joint : impl_->joints) names.push_back(joint.name);
  return names;
}

}  // namespace kappa::models
