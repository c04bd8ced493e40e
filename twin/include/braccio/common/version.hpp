#pragma once
// The project's version and the commit it was built from (cmake/BraccioVersion.cmake), said once
// for every binary's --version and the gateway's Welcome.server_version.
#include <string>
#include <string_view>

namespace braccio::version {

const char* number();  // "0.1.0": project(VERSION) in the top CMakeLists.txt
// The git commit the build was made from ("4ffff28c0a1b", "-modified" after it if the tree had
// changes), or "unknown" when the sources were not a git checkout.
const char* commit();

/// "braccio-gateway 0.1.0 (4ffff28c0a1b)": what `program --version` prints.
inline std::string line(std::string_view program) {
  return std::string(program) + " " + number() + " (" + commit() + ")";
}

}  // namespace braccio::version
