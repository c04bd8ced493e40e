// The braccio CLI's conventions (issue 24): no input aborts it, a usage error exits 2 with what
// was wrong and the option or subcommand meant, numbers are read whole or refused, a file that
// cannot be read says why. The real binary, on a port where no gateway listens: each of these
// is refused before anything would connect.

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "braccio/common/build_paths.hpp"
#include "test_support.hpp"

namespace {

struct Outcome {
  int status = -1;
  std::string output;
};

Outcome braccio_cli(const std::string& arguments) {
  const auto [status, output] = braccio::testing::run_command(
      "BRACCIO_PORT=1 " + braccio::build_paths::cli().string() + " " + arguments);
  return {status, output};
}

void expect_usage_error(const std::string& arguments, const std::string& says) {
  const Outcome o = braccio_cli(arguments);
  EXPECT_EQ(o.status, 2) << arguments << "\n" << o.output;
  EXPECT_NE(o.output.find(says), std::string::npos) << arguments << "\n" << o.output;
  EXPECT_EQ(o.output.find("terminate called"), std::string::npos) << o.output;
}

TEST(BraccioCli, APointThatIsNotThreeWholeNumbersIsAUsageErrorNamingTheOption) {
  expect_usage_error("pick-place --pick -130,x,20 --place 1,2,3",
                     "--pick (X,Y,Z in millimetres): 'x' is not a number");
  expect_usage_error("pick-place --pick -130,-130 --place 1,2,3",
                     "--pick: '-130,-130': expected X,Y,Z (3 numbers, mm), got 2");
  expect_usage_error("pick-place --pick -130mm,-130,20 --place 1,2,3", "'-130mm' is not a number");
  expect_usage_error("pick-place --pick 1,2,3 --place 1,nan,3", "'nan' is not a number");
  expect_usage_error("pick-place --pick 1,2,3 --place 1,,3", "'' is not a number");
}

TEST(BraccioCli, AMisspeltOptionOrSubcommandIsNamedWithTheOneMeant) {
  expect_usage_error("pick-place --pik 1,2,3 --place 1,2,3",
                     "--pik is not an option of braccio pick-place: did you mean --pick?");
  expect_usage_error("move 90 90 90 90 90 73 --sped 0.5",
                     "--sped is not an option of braccio move: did you mean --speed?");
  expect_usage_error("pik-place",
                     "'pik-place' is not a subcommand of braccio: did you mean "
                     "pick-place?");
  expect_usage_error("--prot 7447 info",
                     "--prot is not an option of braccio: did you mean --port?");
  expect_usage_error("move 1 2", "servo_deg");
  expect_usage_error("move 90 90 90 90 90 73x", "servo_deg");
  // CLI11's own conversion would take these: every numeric option is read as the points are.
  expect_usage_error("move 90 90 90 90 90 73 --speed nan", "'nan' is not a finite number");
  expect_usage_error("move 90 inf 90 90 90 73", "'inf' is not a finite number");
  expect_usage_error("gripper 1e999", "'1e999' is not a finite number");
}

TEST(BraccioCli, ACsvCellThatIsNotANumberAndAFileThatCannotBeOpenedSayWhat) {
  const std::filesystem::path csv =
      std::filesystem::temp_directory_path() / ("braccio-bad-" + std::to_string(getpid()) + ".csv");
  std::ofstream(csv) << "time_s,M1,M2,M3,M4,M5,M6\n0,90,90,90,90,90,73\n1,120xyz,90,90,90,90,73\n";
  Outcome o = braccio_cli("trajectory " + csv.string());
  EXPECT_EQ(o.status, 1) << o.output;
  EXPECT_NE(o.output.find(csv.string() + ":3: '120xyz' is not a number"), std::string::npos)
      << o.output;
  // A first line of numbers is no header: its typo is refused too.
  std::ofstream(csv) << "0,90,90x,90,90,90,73\n1,90,90,90,90,90,73\n";
  o = braccio_cli("trajectory " + csv.string());
  EXPECT_EQ(o.status, 1) << o.output;
  EXPECT_NE(o.output.find(csv.string() + ":1: '90x' is not a number"), std::string::npos)
      << o.output;
  std::filesystem::remove(csv);
  o = braccio_cli("trajectory /nonexistent/path.csv");
  EXPECT_EQ(o.status, 1) << o.output;
  EXPECT_NE(o.output.find("cannot open /nonexistent/path.csv: No such file or directory"),
            std::string::npos)
      << o.output;
}

TEST(BraccioCli, HelpSaysTheExitStatusesAndNoGatewayIsThree) {
  Outcome o = braccio_cli("--help");
  EXPECT_EQ(o.status, 0) << o.output;
  EXPECT_NE(o.output.find("exit status: 0 done; 1 an error"), std::string::npos) << o.output;
  EXPECT_NE(o.output.find("2 a usage error; 3 no gateway"), std::string::npos) << o.output;
  o = braccio_cli("info");
  EXPECT_EQ(o.status, 3) << o.output;
  EXPECT_NE(o.output.find("no gateway at 127.0.0.1:1"), std::string::npos) << o.output;
}

}  // namespace
