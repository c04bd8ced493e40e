// Kinematics benchmark: FK and IK per call (median ns over many targets), both IK strategies,
// and orocos-KDL's ChainIkSolverPos_LMA (position only, cold from the home pose) on the same
// targets in the same run as the peer. Run it apart from the tests:
//   build/default/twin/bench/braccio-kinematics-bench [targets]

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainiksolverpos_lma.hpp>
#include <random>
#include <vector>

#include "braccio/common/build_paths.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/inverse_kinematics.hpp"
#include "braccio/model/workspace.hpp"

using namespace braccio::model;
using Clock = std::chrono::steady_clock;

namespace {

// Keeps the optimiser from deleting work whose result is unused.
template <class T>
void keep(const T& value) {
  asm volatile("" : : "g"(&value) : "memory");
}

struct Figures {
  double median_ns;
  double p90_ns;
};

// Per-call time for each target: `repeats` calls timed together, divided; median over targets.
Figures time_per_call(size_t targets, int repeats, const std::function<void(size_t)>& call) {
  std::vector<double> ns(targets);
  for (size_t i = 0; i < targets; ++i) {
    const auto start = Clock::now();
    for (int r = 0; r < repeats; ++r) call(i);
    ns[i] = std::chrono::duration<double, std::nano>(Clock::now() - start).count() / repeats;
  }
  std::sort(ns.begin(), ns.end());
  return {ns[ns.size() / 2], ns[ns.size() * 9 / 10]};
}

// The same chain as the URDF, for KDL: root to gripper centre, from the model's joints.
KDL::Chain kdl_chain(const ArmModel& model) {
  std::vector<const Joint*> path;
  for (int link = model.gripper_centre_link(); link != model.root_link();) {
    const Joint& joint =
        model.joints()[static_cast<size_t>(model.links()[static_cast<size_t>(link)].parent_joint)];
    path.insert(path.begin(), &joint);
    link = joint.parent_link;
  }
  KDL::Chain chain;
  for (const Joint* joint : path) {
    const Eigen::Vector3d t = joint->X_PJ.translation();
    const Eigen::Quaterniond r(joint->X_PJ.linear());
    chain.addSegment(KDL::Segment(KDL::Joint(KDL::Joint::None),
                                  KDL::Frame(KDL::Rotation::Quaternion(r.x(), r.y(), r.z(), r.w()),
                                             KDL::Vector(t.x(), t.y(), t.z()))));
    if (joint->type == JointType::kRevolute) {
      chain.addSegment(KDL::Segment(KDL::Joint(
          joint->name, KDL::Vector::Zero(),
          KDL::Vector(joint->axis.x(), joint->axis.y(), joint->axis.z()), KDL::Joint::RotAxis)));
    }
  }
  return chain;
}

}  // namespace

int main(int argc, char** argv) {
  const size_t count = argc > 1 ? static_cast<size_t>(std::atol(argv[1])) : 20000;
  const ArmModel model = ArmModel::load(braccio::build_paths::urdf());

  // Random reachable targets in the lab report's workspace (the same for every solver).
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> xy(-0.4, 0.4), z(0.0, 0.4);
  std::vector<Eigen::Vector3d> targets;
  while (targets.size() < count) {
    const Eigen::Vector3d p(xy(rng), xy(rng), z(rng));
    IkRequest request;
    request.p_WG = p;
    request.check_floor = false;
    if (inside_workspace(model.workspace(), p) && solve_ik(model, request)) targets.push_back(p);
  }
  std::vector<JointPositions> poses;
  for (const auto& p : targets) {
    IkRequest request;
    request.p_WG = p;
    request.check_floor = false;
    poses.push_back(solve_ik(model, request)->q);
  }

  std::printf("braccio-kinematics-bench: %zu reachable random targets in the workspace\n\n",
              targets.size());
  std::printf("%-44s %10s %10s\n", "per call", "median ns", "p90 ns");
  const auto row = [](const char* name, Figures f) {
    std::printf("%-44s %10.0f %10.0f\n", name, f.median_ns, f.p90_ns);
  };

  std::vector<Eigen::Isometry3d> frames;
  row("FK gripper centre (URDF chain)", time_per_call(targets.size(), 64, [&](size_t i) {
        keep(gripper_centre_pose(model, poses[i]));
      }));
  row("FK every link frame (URDF chain)", time_per_call(targets.size(), 64, [&](size_t i) {
        forward_kinematics(model, poses[i], frames);
        keep(frames);
      }));

  const auto ik = [&](IkStrategy strategy, bool floor) {
    return time_per_call(targets.size(), 16, [&, strategy, floor](size_t i) {
      IkRequest request;
      request.p_WG = targets[i];
      request.strategy = strategy;
      request.check_floor = floor;
      keep(solve_ik(model, request));
    });
  };
  const Figures top_down = ik(IkStrategy::kTopDown, false);
  const Figures lab_report_sweep = ik(IkStrategy::kLabReportSweep, false);
  row("IK top_down (closed form)", top_down);
  row("IK lab_report_sweep (closed form)", lab_report_sweep);
  row("IK top_down + floor guard", ik(IkStrategy::kTopDown, true));

  // KDL: Levenberg-Marquardt, position only, cold start at the home pose for every target.
  const KDL::Chain chain = kdl_chain(model);
  Eigen::Matrix<double, 6, 1> weights;
  weights << 1, 1, 1, 0, 0, 0;
  KDL::ChainIkSolverPos_LMA kdl(chain, weights);
  KDL::ChainFkSolverPos_recursive kdl_fk(chain);
  const KDL::JntArray home(chain.getNrOfJoints());
  KDL::JntArray solution(chain.getNrOfJoints());
  int kdl_failures = 0;
  double kdl_worst_mm = 0.0;
  const Figures kdl_figures = time_per_call(targets.size(), 1, [&](size_t i) {
    const KDL::Frame goal(KDL::Vector(targets[i].x(), targets[i].y(), targets[i].z()));
    if (kdl.CartToJnt(home, goal, solution) < 0) ++kdl_failures;
  });
  for (size_t i = 0; i < targets.size(); ++i) {  // accuracy, outside the timing
    const KDL::Frame goal(KDL::Vector(targets[i].x(), targets[i].y(), targets[i].z()));
    kdl.CartToJnt(home, goal, solution);
    KDL::Frame reached;
    kdl_fk.JntToCart(solution, reached);
    kdl_worst_mm = std::max(kdl_worst_mm, (reached.p - goal.p).Norm() * 1e3);
  }
  row("KDL ChainIkSolverPos_LMA (cold, position)", kdl_figures);

  double ours_worst_mm = 0.0;
  for (size_t i = 0; i < targets.size(); ++i) {
    ours_worst_mm =
        std::max(ours_worst_mm,
                 (gripper_centre_pose(model, poses[i]).translation() - targets[i]).norm() * 1e3);
  }
  std::printf("\nKDL / top_down median ratio: %.1fx   KDL / lab_report_sweep: %.1fx\n",
              kdl_figures.median_ns / top_down.median_ns,
              kdl_figures.median_ns / lab_report_sweep.median_ns);
  std::printf(
      "worst position error: closed form %.2g mm; KDL %.2g mm, %d of %zu solves reported "
      "failure (KDL ignores joint limits)\n",
      ours_worst_mm, kdl_worst_mm, kdl_failures, targets.size());
  return 0;
}
