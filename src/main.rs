fn main() {
    println!("dembond: being built");
}
