#include "tool_common.h"

#include <iostream>

#include <boost/program_options/errors.hpp>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl_tools {

int runTool(const char* tool_name, const std::function<int()>& body) {
  try {
    return body();
  } catch (const boost::program_options::error& e) {
    std::cerr << tool_name << ": " << e.what() << " (see " << tool_name << " --help)\n";
    return kExitUsage;
  } catch (const pcl_hfl::InvalidInputError& e) {
    std::cerr << tool_name << ": error: " << e.what() << "\n";
    return kExitFailed;
  } catch (const std::exception& e) {
    std::cerr << tool_name << ": error: " << e.what() << "\n";
    return kExitFailed;
  }
}

void logInfo(const std::string& line) { std::cerr << line << "\n"; }

}  // namespace pcl_hfl_tools
