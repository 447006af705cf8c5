// strata: the command-line front end. Subcommands live in cmd_*.cpp.
#include <csignal>
#include <cstdio>
#include <exception>

#include "commands.h"
#include "strata/huge_pages.h"

int main(int argc, char** argv) {
  strata::ReexecWithHugePageMalloc(argv);
  // Past a file size limit (ulimit -f) a write then fails with EFBIG, which the store
  // reports like a full disk (and rolls back), instead of the process being killed.
  std::signal(SIGXFSZ, SIG_IGN);
  CLI::App app{"Strata: a versioned TSDF map server for submerged mines", "strata"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "strata 0.1.0");
  strata::apps::RegisterLogCommands(app);
  strata::apps::RegisterSimulateCommand(app);
  strata::apps::RegisterStoreCommands(app);
  strata::apps::RegisterEvalCommands(app);
  strata::apps::RegisterLocalizeCommand(app);
  strata::apps::RegisterSlamCommand(app);
  strata::apps::RegisterExportCommands(app);
  strata::apps::RegisterServeCommands(app);
  strata::apps::RegisterClientCommands(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "strata: usage error: %s (see --help)\n", e.what());
    return 2;
  } catch (const strata::apps::DataError& e) {
    std::fprintf(stderr, "strata: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "strata: internal error: %s\n", e.what());
    return 1;
  }
  return 0;
}
