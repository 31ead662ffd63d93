// diffustereo: calibrated photos of a person -> a detailed, watertight mesh.
#include <cstdio>
#include <exception>

#include "diffustereo/exe/commands.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/interrupt.h"
#include "diffustereo/util/log.h"

int main(int argc, char** argv) {
  using namespace diffustereo;
  CLI::App app{
      "diffustereo: multi-view human reconstruction with diffusion stereo"};
  app.require_subcommand(1);
  app.fallthrough();  // -q also after the subcommand
  app.set_version_flag("--version", "diffustereo 0.1.0");
  bool quiet = false;
  app.add_flag("-q,--quiet", quiet, "Only print warnings and errors");
  RegisterImportCommand(app);
  RegisterExportCommand(app);
  RegisterInfoCommand(app);
  RegisterMasksCommand(app);
  RegisterSynthCommands(app);
  RegisterCoarseCommands(app);
  RegisterBodyCommands(app);
  RegisterStereoCommand(app);
  RegisterEvalStereoCommand(app);
  RegisterTrainCommand(app);
  RegisterFuseCommand(app);
  RegisterTextureCommands(app);
  RegisterReconstructCommand(app);
  RegisterReconstructBatchCommand(app);
  RegisterDemoCommand(app);
  app.parse_complete_callback([&] {
    if (quiet) SetLogLevel(LogLevel::kWarning);
  });
  InstallInterruptHandlers();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const Interrupted& e) {
    std::fprintf(stderr,
                 "\n%s: stopped; finished outputs are kept and no partial file "
                 "is left. Run the same command again to resume.\n",
                 e.what());
    return 128 + e.signal();
  } catch (const Error& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  } catch (const InternalError& e) {
    std::fprintf(stderr, "internal error (please report): %s\n", e.what());
    return 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
