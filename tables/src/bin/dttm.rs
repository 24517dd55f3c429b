fn main() {
    let d = dttm_tables::model::Device::new(&dttm_tables::design::Design::paper_2009());
    println!("{:?}", d.upper);
    let a = dttm_tables::analysis::analyse(&d).unwrap();
    println!("{:#?}", a);
    for t in a.transitions() {
        println!("{:?}", t);
    }
}
