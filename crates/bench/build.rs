// Embed an rpath to libtorch's lib directory (reported by torch-sys through `links = "tch"`),
// so the binaries and tests of this crate run without LD_LIBRARY_PATH.
fn main() {
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
}
