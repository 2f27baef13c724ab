#[test]
fn sizes() {
    use core::mem::size_of;
    eprintln!(
        "controller {}",
        size_of::<infeat::controller::PaperController<f32, 2>>()
    );
    eprintln!("node {}", size_of::<infeat::node::PaperNode<f32, 2>>());
    eprintln!("smpc {}", size_of::<infeat::smpc::Smpc30<f32>>());
    eprintln!("qp {}", size_of::<infeat::qp::DenseQp<f32, 60, 90>>());
    eprintln!(
        "cand {}",
        size_of::<infeat::controller::CandidateModel<f32>>()
    );
    eprintln!("path {}", size_of::<infeat::path::Path<f32, 256>>());
    eprintln!(
        "sel {}",
        size_of::<infeat::model_selection::ModelSelector<f32, 2, 20>>()
    );
    eprintln!(
        "cfg {}",
        size_of::<infeat::controller::ControllerConfig<f32, 2>>()
    );
}
